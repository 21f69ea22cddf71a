"""The fused Python-loop step (codesign.fused, ``imsmc.engine``) against the Python step it
replaces: every sub-solve of a Python run reproduced by the exact unrolled solve (same status,
same iteration count, same iterate), the paper's runs identical column for column, the
compact (C-friendly) and nested (VM) forms identical, and the engine choice checked."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_X0, paper_plant

from codesign.compiled import c_compiler
from codesign.controllers import make_controller
from codesign.errors import ConfigError
from codesign.simulate import simulate
from codesign.unrolled import STATUSES, UnrolledSolve

STEPS = 200


def _pair(params: dict, delta: float = 0.8, steps: int = STEPS):  # noqa: ANN202
    plant = paper_plant(delta)
    out = []
    for engine in ("python", "fused"):
        ctrl = make_controller("imsmc", {**params, "engine": engine}, plant.nominal())
        with np.errstate(all="ignore"):
            out.append(simulate(plant, ctrl, PAPER_X0, steps))
    return out


@pytest.mark.parametrize("delta", [0.8, 2.0])
@pytest.mark.parametrize("solver", ["gauss-newton", "lm"])
def test_paper_runs_are_the_python_runs(delta: float, solver: str) -> None:
    """Zero start, the paper's formulation: every column, the trajectory and the summary
    (diagnostics included) equal the Python step's."""
    py, fu = _pair({"solver": solver}, delta)
    assert py.status == fu.status and len(py.x) == len(fu.x)
    np.testing.assert_allclose(fu.x, py.x, rtol=1e-12, atol=1e-14)
    for c in ("status", "in_band", "fallback", "iters", "jac_rank", "unattained", "ill_posed"):
        assert fu.extra[c] == py.extra[c], c
    for c in ("mu0_raw", "mu0", "G1", "G2", "L1", "L2", "J", "varpi1", "G_norm"):
        np.testing.assert_allclose(fu.extra[c], py.extra[c], rtol=1e-10, atol=1e-13, equal_nan=True)
    assert fu.summary.keys() == py.summary.keys()
    for k, v in py.summary.items():
        if isinstance(v, float):
            assert fu.summary[k] == pytest.approx(v, rel=1e-10, abs=1e-13), k
        else:
            assert fu.summary[k] == v, k
    assert fu.params["engine_used"] == "fused" and py.params["engine_used"] == "python"


def _python_solves(solver: str, formulation: str, init: str, steps: int = 100) -> tuple:
    plant = paper_plant(0.8)
    params = {"solver": solver, "formulation": formulation, "init": init, "diagnostics": False,
              "engine": "python"}
    ctrl = make_controller("imsmc", params, plant.nominal())
    calls = []
    for name, sol in ctrl.solvers.items():
        def record(v0, p, orig=sol.solve, name=name):  # noqa: ANN001, ANN202
            res = orig(v0, p)
            calls.append((name, v0.copy(), p.copy(), res))
            return res
        sol.solve = record
    with np.errstate(all="ignore"):
        simulate(plant, ctrl, PAPER_X0, steps)
    return ctrl, calls


@pytest.mark.parametrize("init", ["zero", "warm"])
@pytest.mark.parametrize("formulation", ["paper", "regularized", "certified"])
@pytest.mark.parametrize("solver", ["gauss-newton", "lm"])
def test_exact_solve_is_the_python_solver(solver: str, formulation: str, init: str) -> None:
    """Every solve of a Python run, on the same data: same status (ok, max_iter, stalled,
    xtol), same iteration count, same iterate to 1e-9 (the solver's own statuses vary over
    these runs, so each stop is exercised)."""
    ctrl, calls = _python_solves(solver, formulation, init)
    exact = {n: UnrolledSolve(ctrl.problem.subproblems[n], solver, ctrl.solver_options, 0,
                              exact=True) for n in ctrl.solvers}
    seen = set()
    for name, v0, p, res in calls:
        v, f, ok, opt, it, code = (np.asarray(o).ravel() for o in exact[name].function(v0, p))
        assert STATUSES[int(code[0])] == res.status, (name, res.status)
        assert int(it[0]) == res.iters and bool(ok[0]) == res.usable
        if np.isfinite(res.v).all():
            assert np.abs(v - res.v).max() <= 1e-9 * (1 + np.abs(res.v).max())
            assert opt[0] == pytest.approx(res.opt, rel=1e-9, abs=1e-15)
        seen.add(res.status)
    assert "ok" in seen


def test_compact_form_equals_nested_form() -> None:
    """The mapaccum loop (for C) and the nested levels (VM) are the same iteration."""
    ctrl, calls = _python_solves("gauss-newton", "certified", "warm", 60)
    for name in ctrl.solvers:
        sub = ctrl.problem.subproblems[name]
        a = UnrolledSolve(sub, "gauss-newton", ctrl.solver_options, 0, exact=True)
        b = UnrolledSolve(sub, "gauss-newton", ctrl.solver_options, 0, exact=True, compact=True)
        for n, v0, p, _ in calls:
            if n == name:
                for x, y in zip(a.function(v0, p), b.function(v0, p), strict=True):
                    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_warm_and_regularized_runs_agree_until_round_off_grows() -> None:
    """Beyond the paper's runs the two steps differ by round-off (numpy against CasADi
    arithmetic for s, ϖ1 and the line search), which the ill-posed warm problem amplifies:
    the first 50 steps agree to 1e-9."""
    py, fu = _pair({"formulation": "regularized", "init": "warm"}, 0.8, 50)
    np.testing.assert_allclose(fu.x, py.x, rtol=1e-9, atol=1e-12)
    assert fu.extra["status"] == py.extra["status"]


def test_engine_choice() -> None:
    """auto: fused where it applies, the Python step (with the reason) where it does not;
    fused where it cannot be: a one-line error naming imsmc.engine."""
    model = paper_plant().nominal()
    assert make_controller("imsmc", {}, model).engine == "fused"
    ip = make_controller("imsmc", {"solver": "ipopt"}, model)
    assert ip.engine == "python" and "ipopt" in ip.params()["engine_reason"]
    rej = make_controller("imsmc", {"reject": ["opt"]}, model)
    assert rej.engine == "python"
    with pytest.raises(ConfigError, match=r"^imsmc\.engine: "):
        make_controller("imsmc", {"solver": "ipopt", "engine": "fused"}, model)
    with pytest.raises(ConfigError, match=r"^imsmc\.engine: "):
        make_controller("imsmc", {"formulation": "certified", "engine": "fused"}, model)


def test_window_of_one_step() -> None:
    """N = 1 (empty history blocks) runs fused and equals the Python step."""
    py, fu = _pair({"N": 1}, 0.8, 60)
    np.testing.assert_allclose(fu.x, py.x, rtol=1e-9, atol=1e-12)


def test_missing_deferred_column_is_an_error() -> None:
    """A controller that defers a column and does not give it after the run is a bug, not
    an empty column."""
    plant = paper_plant()
    ctrl = make_controller("imsmc", {}, plant.nominal())
    ctrl.finish_columns = lambda: {}  # type: ignore[method-assign]
    with pytest.raises(RuntimeError, match="finish_columns"):
        simulate(plant, ctrl, PAPER_X0, 5)


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler")
@pytest.mark.parametrize("params", [{}, {"formulation": "regularized", "init": "warm", "solver": "lm"}])
def test_c_code_gives_the_vm_bytes(params: dict) -> None:
    """imsmc.fused_codegen: the C library (compact loops) gives the VM's run (nested levels)
    bit for bit: the same bytes with or without a compiler."""
    plant = paper_plant(2.0)
    runs = [simulate(plant, make_controller("imsmc", {**params, "fused_codegen": c}, plant.nominal()),
                     PAPER_X0, 120) for c in (False, True)]
    assert runs[0].params["engine_used"] == "fused"
    np.testing.assert_array_equal(runs[1].x, runs[0].x)
    for c, col in runs[0].extra.items():
        if c != "solve_us":
            np.testing.assert_array_equal(np.asarray(runs[1].extra[c]), np.asarray(col), err_msg=c)
