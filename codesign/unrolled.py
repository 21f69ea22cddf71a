"""One sub-problem solve as a CasADi graph: the Python solvers' own iteration, unrolled.

:class:`UnrolledSolve` is ``solve(v0, p) → (v, f(v), ok, opt, iters)``: Gauss-Newton with its
Armijo backtracking (a chain of ``Switch`` levels, so an accepted α = 1 costs one ``f``) or
Levenberg-Marquardt with Nielsen's damping, on the formulas of
:class:`codesign.solvers.common.LeastSquares` (``gn``, ``lm``, ``pred``, ``f``) built by
:func:`codesign.solvers.make_solver`. ``opt`` is the KKT residual of :mod:`codesign.solvers`
at the returned ``v`` (the same formula as the Python solvers'), so a caller applies the one
criterion ``opt ≤ gtol · max(1, |f|)`` (:func:`codesign.solvers.stationary`) to it.

Two counts:

- **fixed** (``adaptive=False``): exactly ``iters`` iterations, no early stop: the Python
  solver with ``fixed_iters = iters`` (``iters`` out = ``iters``);
- **adaptive** (``adaptive=True``): at most ``iters`` iterations, each a ``Switch`` that is
  skipped once an iterate is stationary by the common criterion (the frozen iterate is kept):
  the Python solver's own stop at ``gtol`` with ``max_iter = iters`` (``iters`` out = the
  iterations taken). A skipped iteration costs a branch, not its arithmetic.

``ok`` = ``v`` and ``f(v)`` finite (a compiled solve has no other failure; the caller reads
``opt`` for stationarity).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from codesign.problem import SubProblem
from codesign.solvers import make_solver

__all__ = ["UnrolledSolve", "finite"]


def finite(x: ca.MX | ca.SX) -> ca.MX | ca.SX:
    """1 when every entry is finite (``|x| < inf`` is false for NaN and ±inf).

    Parameters
    ----------
    x
        A CasADi expression.

    Returns
    -------
    MX or SX
        The 0/1 flag.
    """
    return ca.mmin(ca.fabs(x) < ca.inf) if x.numel() else 1


class UnrolledSolve:
    """``solve(v0, p) → (v, f(v), ok, opt, iters)`` for one sub-problem (module docstring).

    Parameters
    ----------
    sub
        The sub-problem.
    solver_name
        ``gauss-newton`` or ``lm``.
    options
        The solver's options (``fixed_iters`` is replaced by ``iters``).
    iters
        The fixed count, or the maximum with ``adaptive``.
    adaptive
        Stop (freeze) at the first stationary iterate.
    """

    def __init__(self, sub: SubProblem, solver_name: str, options: dict[str, Any], iters: int,
                 adaptive: bool = False):
        solver = make_solver(solver_name, sub, {**options, "fixed_iters": iters})
        lsq = solver.lsq  # type: ignore[attr-defined]
        self.sub, self.options, self.iters, self.adaptive = sub, solver.options, iters, adaptive
        self.gtol = float(self.options["gtol"])
        self.fns = lsq.functions
        self.bounded = bool(lsq.bounded)
        self.lb, self.ub = np.asarray(lsq.lb, float), np.asarray(lsq.ub, float)
        nv, np_ = sub.nv, sub.p.numel()
        self.v0 = ca.MX.sym("v0", nv)
        self.p = ca.MX.sym("p", np_)
        body = self._gn if solver_name == "gauss-newton" else self._lm
        v, n_it, opt = body(self.v0, self.p)
        f = self.fns["f"](v, self.p)
        ok = ca.logic_and(finite(v), finite(f))
        self.function = ca.Function(
            f"solve_{sub.name}", [self.v0, self.p], [v, f, ok, opt, n_it], ["v0", "p"],
            ["v", "f", "ok", "opt", "iters"],
        )
        # w from v: w_fixed of p with the free entries replaced (SubProblem.expand)
        self.expand = ca.Function(f"expand_{sub.name}", [sub.v, sub.p], [sub.w_of_v])

    def start(self, w: ca.MX, warm: bool) -> ca.MX:
        """The first iterate: ``w``'s free entries (``warm``) or zero, slacks 0
        (:meth:`codesign.problem.SubProblem.restrict`).

        Parameters
        ----------
        w
            The previous step's ``(L, G, μ0)``.
        warm
            Start from ``w`` rather than zero.

        Returns
        -------
        MX
            ``v0``.
        """
        sub = self.sub
        v = w[sub.free.tolist()] if warm else ca.MX.zeros(sub.free.size)
        return ca.vertcat(v, ca.MX.zeros(sub.n_slack)) if sub.n_slack else v

    def project(self, v: ca.MX) -> ca.MX:
        """``v`` clipped to the sub-problem's bounds (unchanged without bounds).

        Parameters
        ----------
        v
            An iterate.

        Returns
        -------
        MX
            The projected iterate.
        """
        if not self.bounded:
            return v
        return ca.fmin(ca.fmax(v, ca.DM(self.lb)), ca.DM(self.ub))

    def _stationary(self, opt: ca.MX, f: ca.MX) -> ca.MX:
        return opt <= self.gtol * ca.fmax(1, ca.fabs(f))

    def _iterate(self, step: ca.Function, state: list[ca.MX], p: ca.MX) -> tuple[list[ca.MX], Any]:
        """``iters`` applications of ``step: (state, p) → (state', conv, opt)``; adaptive:
        each one a ``Switch`` that keeps the state once ``conv``. Returns the final state and
        the iterations taken (steps from a non-stationary iterate)."""
        if not self.adaptive:
            for _ in range(self.iters):
                state = step(*state, p)[:-2]
            return state, ca.MX(self.iters)
        syms = [ca.MX.sym(f"s{i}", s.sparsity()) for i, s in enumerate(state)]
        ps = ca.MX.sym("p", p.sparsity())
        frozen = ca.Function("frozen", [*syms, ps], [*syms, 1])
        run = ca.Function("run", [*syms, ps], step(*syms, ps)[:-1])
        sw = ca.Function.if_else(f"{self.sub.name}_iter", frozen, run)
        done, n_it = ca.MX(0), ca.MX(0)
        for _ in range(self.iters):
            *state, conv = sw(done, *state, p)
            n_it = n_it + 1 - conv
            done = conv
        return state, n_it

    def _gn(self, v: ca.MX, p: ca.MX) -> tuple[ca.MX, Any, ca.MX]:
        """:class:`codesign.solvers.gauss_newton.GaussNewton`: per iteration one ``gn`` and
        the Armijo backtracking α = 1, ½, …; none accepted → v kept."""
        c1, mb = float(self.options["c1"]), int(self.options["max_backtracks"])
        nv, np_ = self.sub.nv, self.p.numel()
        vs, ds, grads = ca.MX.sym("v", nv), ca.MX.sym("d", nv), ca.MX.sym("g", nv)
        f0, ps, vts = ca.MX.sym("f0"), ca.MX.sym("p", np_), ca.MX.sym("vt", nv)
        args = [vs, ds, f0, grads, ps]
        level = ca.Function(f"{self.sub.name}_bt{mb}", args, [vs])  # no α accepted: v kept
        for j in reversed(range(mb)):
            vt = self.project(vs + (0.5**j) * ds)
            ft = self.fns["f"](vt, ps)
            accept = ft <= f0 + c1 * ca.dot(grads, vt - vs)
            take = ca.Function("take", [*args, vts], [vts])
            nxt = ca.Function("next", [*args, vts], [level(*args)])
            switch = ca.Function.if_else(f"{self.sub.name}_bt{j}_sw", take, nxt)
            level = ca.Function(f"{self.sub.name}_bt{j}", args, [switch(accept, *args, vt)])
        f, grad, d, opt = self.fns["gn"](vs, ps)
        if self.adaptive:  # a stationary iterate is kept, no step from it
            keep = ca.Function(f"{self.sub.name}_keep", args, [vs])
            level = ca.Function.if_else(f"{self.sub.name}_stop", keep, level)
            v_next = level(self._stationary(opt, f), vs, d, f, grad, ps)
        else:
            v_next = level(vs, d, f, grad, ps)
        step = ca.Function("gn_step", [vs, ps], [v_next, self._stationary(opt, f), opt])
        (v,), n_it = self._iterate(step, [self.project(v)], p)
        return v, n_it, self.fns["gn"](v, p)[3]

    def _lm(self, v: ca.MX, p: ca.MX) -> tuple[ca.MX, Any, ca.MX]:
        """:class:`codesign.solvers.lm.LevenbergMarquardt`, Nielsen's damping."""
        v = self.project(v)
        lam = float(self.options["tau"]) * ca.fmax(1e-12, self.fns["lm"](v, p, 1.0)[4])
        vs, ps, ls, ns = ca.MX.sym("v", v.sparsity()), ca.MX.sym("p", p.sparsity()), ca.MX.sym("lam"), ca.MX.sym("nu")
        f, _, d, pred_d, _, opt = self.fns["lm"](vs, ps, ls)
        vt = self.project(vs + d)
        pred = self.fns["pred"](vs, vt - vs, ps) if self.bounded else pred_d
        ft = self.fns["f"](vt, ps)
        conv = self._stationary(opt, f) if self.adaptive else ca.MX(0)
        good = ca.logic_and(ca.logic_and(pred > 0, ft < f), 1 - conv)
        rho = (f - ft) / pred
        step = ca.Function("lm_step", [vs, ls, ns, ps], [
            ca.if_else(good, vt, vs),
            ca.if_else(conv, ls, ca.if_else(good, ls * ca.fmax(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), ls * ns)),
            ca.if_else(conv, ns, ca.if_else(good, 2.0, 2.0 * ns)),
            conv, opt,
        ])
        (v, _, _), n_it = self._iterate(step, [v, lam, ca.MX(2.0)], p)
        return v, n_it, self.fns["lm"](v, p, 1.0)[5]
