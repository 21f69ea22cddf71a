"""Every public name of ``import codesign as cd`` has numpydoc Parameters/Returns sections
that document every parameter (as python-control's test_docstrings does)."""

from __future__ import annotations

import inspect
import subprocess
import sys

import pytest

import codesign as cd

docscrape = pytest.importorskip("numpydoc.docscrape")


def _documented(doc: docscrape.NumpyDocString) -> set[str]:
    names: set[str] = set()
    for p in doc["Parameters"] + doc["Other Parameters"] + doc["Attributes"]:
        for part in p.name.split(","):  # "nu, nx : int" documents both
            names.add(part.strip().lstrip("*"))
    return names


PUBLIC = [n for n in cd.__all__ if not n.startswith("_")]


def test_all_is_curated_and_resolvable() -> None:
    assert {"Plant", "design_surface", "make_controller", "simulate", "load_study", "run_study",
            "register_formulation", "ProblemSpec", "SymbolicContext", "compare_controllers"} <= set(PUBLIC)
    for name in PUBLIC:
        assert getattr(cd, name) is not None
    with pytest.raises(AttributeError):
        cd.not_a_name  # noqa: B018


def test_import_is_lazy() -> None:
    code = "import sys, codesign; print(int(any(m in sys.modules for m in ('casadi', 'cvxpy', 'scipy'))))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "0"


@pytest.mark.parametrize("name", [n for n in PUBLIC if n != "__version__"])
def test_public_name_documents_every_parameter(name: str) -> None:
    obj = getattr(cd, name)
    doc = docscrape.NumpyDocString(inspect.getdoc(obj) or "")
    assert doc["Summary"], f"{name}: no summary line"
    target = obj.__init__ if inspect.isclass(obj) else obj
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return  # exceptions: the summary says what they carry
    params = [n for n, p in inspect.signature(target).parameters.items()
              if n not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    missing = [p for p in params if p not in _documented(doc)]
    assert not missing, f"{name}: parameters not documented in its Parameters section: {missing}"
    if inspect.isfunction(obj):
        assert doc["Returns"] or doc["Yields"], f"{name}: no Returns section"
    if inspect.isclass(obj):  # its public methods too
        for mname, meth in vars(obj).items():
            fn = meth.__func__ if isinstance(meth, classmethod | staticmethod) else meth
            if mname.startswith("_") or not inspect.isfunction(fn):
                continue
            mdoc = docscrape.NumpyDocString(inspect.getdoc(fn) or "")
            mparams = [n for n, p in inspect.signature(fn).parameters.items()
                       if n not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
            mmissing = [p for p in mparams if p not in _documented(mdoc)]
            assert not mmissing, f"{name}.{mname}: parameters not documented: {mmissing}"
            assert mdoc["Returns"] or mdoc["Yields"], f"{name}.{mname}: no Returns section"


def test_the_check_catches_an_undocumented_parameter() -> None:
    def f(a: int, b: int) -> int:
        """Add.

        Parameters
        ----------
        a : int
            One.

        Returns
        -------
        int
            The sum.
        """
        return a + b

    doc = docscrape.NumpyDocString(inspect.getdoc(f) or "")
    assert "b" not in _documented(doc) and "a" in _documented(doc)
