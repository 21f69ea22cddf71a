"""Sphinx configuration: furo, MyST pages (docs/*.md), executed MyST notebooks (myst-nb),
autodoc + numpydoc for the public API. Build: ``.ci/docs-build`` (warnings are errors)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = str(Path(__file__).resolve().parent.parent)
sys.path.insert(0, ROOT)
# the notebook kernels are subprocesses: they must import this checkout's codesign too
os.environ["PYTHONPATH"] = os.pathsep.join([ROOT, *filter(None, [os.environ.get("PYTHONPATH")])])
os.environ.setdefault("MPLBACKEND", "Agg")

project = "codesign"
author = "codesign developers"
copyright = "2026, codesign developers"  # noqa: A001

extensions = ["myst_nb", "sphinx.ext.autodoc", "numpydoc", "sphinx.ext.mathjax"]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
# bench-suite.md: a generated table without a title, shown in the README
exclude_patterns = ["_build", "results", "bench-suite.md", "Thumbs.db", ".DS_Store"]
html_theme = "furo"
html_title = "codesign"

myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
nb_execution_mode = "force"
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_show_tb = True

autodoc_typehints = "none"  # numpydoc sections carry the types
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
suppress_warnings = ["myst.header"]
