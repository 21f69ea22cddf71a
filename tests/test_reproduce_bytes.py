"""Behaviour pinned: ``codesign reproduce`` rewrites the committed ``paper_figures/output`` files
byte for byte (every trajectory CSV, ``summary.csv`` and ``claims.json``).

The reference is whatever is committed (regenerate it with ``codesign reproduce`` when a
change of numbers is intended). Timing CSVs and ``provenance.json`` hold times, paths and the
git revision, and are not compared.

Floating-point results differ in the last bits between CPUs (OpenBLAS and NumPy pick SIMD
kernels by CPU), and a diverging run (C13's warm start) amplifies that into different numbers.
So the comparison is exact on the platform that generated the reference (``platform`` in
the committed ``provenance.json``); on another platform differing bytes are an expected
failure that names the files, and only the set of files written is checked.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import pytest

from codesign.cli import main as cli_main

COMMITTED = Path(__file__).resolve().parent.parent / "paper_figures" / "output"


def pinned(folder: Path) -> list[str]:
    """The files the test compares, relative to ``folder``."""
    csvs = [p for p in folder.rglob("*.csv") if not p.name.endswith(".timing.csv")]
    return sorted(str(p.relative_to(folder)) for p in [*csvs, folder / "claims.json"] if p.is_file())


def _platform() -> str:
    return json.loads((COMMITTED / "provenance.json").read_text(encoding="utf-8"))["platform"]


@pytest.mark.slow
def test_reproduce_rewrites_committed_outputs(tmp_path: Path) -> None:
    expected = pinned(COMMITTED)
    assert "summary.csv" in expected and "claims.json" in expected
    assert sum(name.startswith("example") for name in expected) >= 7  # the trajectory CSVs
    out = tmp_path / "out"
    assert cli_main(["reproduce", "--out", str(out)]) == 0
    assert pinned(out) == expected  # no file missing, none new
    differ = [n for n in expected if (out / n).read_bytes() != (COMMITTED / n).read_bytes()]
    if not differ:
        return
    here = platform.platform()
    if here != _platform():
        pytest.xfail(f"reference made on {_platform()}, this is {here}; bytes differ in {differ}")
    pytest.fail(f"reproduce changed {differ} (regenerate paper_figures/output if intended)")
