"""The compiled closed loop: Algorithm 1 and the plant as one CasADi Function, run with
``mapaccum`` over K steps and ``map`` over many runs (Monte Carlo), optionally as C code.

One step (:meth:`CompiledImsmc.step_function`) is the same Algorithm 1 as
:class:`codesign.controllers.imsmc.ImsmcController`, written as a CasADi graph:

1. data table (step 1, 5): ``X(k−1) ← X(k)``, ``X(k) ← [x(k), …]``;
2. ``s(k) = Ḡ(k) x(k)``, ``Ḡ = [G I] T`` with G of the previous step's w;
3. compensator ``ϖ1(k−1) += s(k) − [(1 − μ0(k−1)) s(k−1) − ξT sgn s(k−1)]`` (k ≥ 1);
4. ``‖s‖ > Ω``: the ``full`` solve, μ0 rule (≥ 1 → 0.99, ≤ 0 → 0.01) and the ``LG``
   re-solve when it clipped (``resolve = "clipped"``) or always (``"always"``);
   ``‖s‖ ≤ Ω``: the ``L`` solve with G, μ0 kept. The two branches are a CasADi ``Switch``
   (only the taken one is evaluated);
5. fallback: a solve whose final iterate ``v`` or ``f(v)`` is not finite fails and the step
   keeps the previous ``(L, G, μ0)`` — with a fixed iteration count, non-finite is the only
   failure there is (no iteration limit, no stall);
6. ``u = U(k−1)L + δu`` (UBS-15, UBS-16) from the problem's ``law`` Function;
7. plant ``x(k+1) = (A + DΔE) x(k) + B u(k) + f(k)``, ``A + DΔE`` and ``f`` being inputs so
   that one Function serves every Δ and disturbance.

The sub-problem solves are the solvers' own formulas (:class:`codesign.solvers.common.
LeastSquares` ``gn``, ``lm``, ``pred``, ``f``, built by :func:`codesign.solvers.make_solver`)
unrolled ``iters`` times: Gauss-Newton with its Armijo backtracking (a chain of ``Switch``
levels, so an accepted α = 1 costs one ``f``), or Levenberg-Marquardt with Nielsen's damping
(``if_else``). With ``solver_options.fixed_iters = n`` the Python controller runs exactly the
same iteration, and both paths agree to round-off (tests/test_compiled.py). Otherwise the
compiled engine runs :data:`DEFAULT_ITERS` iterations where the Python solver stops at its
tolerance (1e-10 on the gradient).

C code: :func:`compile_function` generates C for a Function, compiles it with the machine's C
compiler (``$CC`` or ``cc``/``gcc``, ``-O2 -shared -fPIC``) into ``$CODESIGN_CACHE`` (default
``~/.cache/codesign``) under the sha256 of the source, and loads it with ``casadi.external``;
without a compiler it returns the Function unchanged (CasADi's virtual machine). Nothing is
downloaded.

Sweeps: :func:`run_batch` is the ``--engine compiled`` contract of :mod:`codesign.sweep`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from codesign.controllers.imsmc import ImsmcConfig
from codesign.errors import CodesignError
from codesign.metrics import compute_metrics
from codesign.params import parse_params
from codesign.plant import DisturbanceWindow, NominalModel, Plant, as_matrix
from codesign.problem import FastFunction, SubProblem, build_problem
from codesign.simulate import DIVERGENCE_THRESHOLD
from codesign.solvers import make_solver, merge_options, solver_plugin
from codesign.surface import resolve_surface

__all__ = [
    "DEFAULT_ITERS",
    "COMPILED_SOLVERS",
    "CompiledImsmc",
    "CompiledRun",
    "UnrolledSolve",
    "compile_function",
    "c_compiler",
    "cache_dir",
    "disturbance_sequence",
    "run_batch",
]

#: iterations per sub-solve when the config asks for an adaptive solver (fixed_iters = 0).
#: From the zero start, on Example 1 (both cases) the adaptive solvers stop after at most
#: 1 Gauss-Newton and 8 LM iterations (docs/performance.md); GN gets one spare iteration.
DEFAULT_ITERS = {"gauss-newton": 2, "lm": 8}
COMPILED_SOLVERS = ("gauss-newton", "lm")
#: telemetry rows of the step's output ``y`` beyond x, u, s (see :attr:`CompiledImsmc.rows`)
_FLAGS = ("mu0_raw", "mu0", "J", "iters", "in_band", "fallback", "clipped", "resolved",
          "G_tried", "failed_sub")
_FAILED_SUB = {1: "L", 2: "full", 3: "LG"}  # failed_sub code → sub-problem name


def _finite(x: ca.MX | ca.SX) -> ca.MX | ca.SX:
    """1 when every entry is finite (``|x| < inf`` is false for NaN and ±inf)."""
    return ca.mmin(ca.fabs(x) < ca.inf) if x.numel() else 1


# --- C code generation and its cache ------------------------------------------------------


def cache_dir() -> Path:
    return Path(os.environ.get("CODESIGN_CACHE") or Path.home() / ".cache" / "codesign")


def c_compiler() -> str | None:
    """The C compiler to use: ``$CC`` if set, else ``cc`` or ``gcc`` on PATH, else None."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return name
    return None


def compile_function(f: ca.Function, codegen: bool | None = None) -> ca.Function:
    """``f`` as compiled C (``casadi.external``), cached on disk by the source's sha256.

    ``codegen``: True requires a compiler (CodesignError without one), None uses one if
    present, False returns ``f``. A failed compile under ``None`` warns and returns ``f``."""
    if codegen is False:
        return f
    cc = c_compiler()
    if cc is None:
        if codegen:
            raise CodesignError("compiled: no C compiler found (set $CC); use codegen=False")
        return f
    name = f.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(f)
        src_path = Path(tmp) / f"{name}.c"
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            cg.generate()
        finally:
            os.chdir(cwd)
        source = src_path.read_bytes()
    digest = hashlib.sha256(source + b"\0-O2 -shared -fPIC").hexdigest()[:24]
    out = cache_dir() / f"{name}_{digest}.so"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
            src = Path(tmp) / f"{name}.c"
            src.write_bytes(source)
            lib = Path(tmp) / out.name
            proc = subprocess.run(
                [cc, "-O2", "-shared", "-fPIC", "-o", str(lib), str(src), "-lm"],
                capture_output=True,
                text=True,
                check=False,
            )
            if proc.returncode != 0:
                msg = f"compiled: {cc} failed on {name}.c: {proc.stderr.strip()[:300]}"
                if codegen:
                    raise CodesignError(msg)
                warnings.warn(msg + "; using the CasADi VM", stacklevel=2)
                return f
            os.replace(lib, out)  # atomic: a concurrent worker sees the whole library or none
    return ca.external(name, str(out))


# --- the fixed-count solvers as CasADi graphs ---------------------------------------------


class UnrolledSolve:
    """``solve(v0, p) → (v, f(v), ok, G_abs)`` for one sub-problem: ``iters`` iterations of
    the Python solver's own step formulas, unrolled; ``ok`` = ``v`` and ``f(v)`` finite."""

    def __init__(self, sub: SubProblem, solver_name: str, options: dict[str, Any], iters: int):
        solver = make_solver(solver_name, sub, {**options, "fixed_iters": iters})
        lsq = solver.lsq  # type: ignore[attr-defined]
        self.sub, self.options, self.iters = sub, solver.options, iters
        self.fns = lsq.functions
        self.bounded = bool(lsq.bounded)
        self.lb, self.ub = np.asarray(lsq.lb, float), np.asarray(lsq.ub, float)
        nv, np_ = sub.nv, sub.p.numel()
        self.v0 = ca.MX.sym("v0", nv)
        self.p = ca.MX.sym("p", np_)
        body = self._gn if solver_name == "gauss-newton" else self._lm
        v = body(self.v0, self.p)
        f = self.fns["f"](v, self.p)
        ok = ca.logic_and(_finite(v), _finite(f))
        self.function = ca.Function(
            f"solve_{sub.name}", [self.v0, self.p], [v, f, ok], ["v0", "p"], ["v", "f", "ok"]
        )
        # w from v: w_fixed of p with the free entries replaced (SubProblem.expand)
        self.expand = ca.Function(f"expand_{sub.name}", [sub.v, sub.p], [sub.w_of_v])

    def project(self, v: ca.MX) -> ca.MX:
        if not self.bounded:
            return v
        return ca.fmin(ca.fmax(v, ca.DM(self.lb)), ca.DM(self.ub))

    def _gn(self, v: ca.MX, p: ca.MX) -> ca.MX:
        """:class:`codesign.solvers.gauss_newton.GaussNewton` with ``fixed_iters``: per
        iteration one ``gn`` and the Armijo backtracking α = 1, ½, …; none accepted → v kept."""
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
        v = self.project(v)
        for _ in range(self.iters):
            f, grad, d, _ = self.fns["gn"](v, p)
            v = level(v, d, f, grad, p)
        return v

    def _lm(self, v: ca.MX, p: ca.MX) -> ca.MX:
        """:class:`codesign.solvers.lm.LevenbergMarquardt` with ``fixed_iters``."""
        v = self.project(v)
        lam = float(self.options["tau"]) * ca.fmax(1e-12, self.fns["lm"](v, p, 1.0)[4])
        nu = ca.MX(2.0)
        for _ in range(self.iters):
            f, _, d, pred_d, _, _ = self.fns["lm"](v, p, lam)
            vt = self.project(v + d)
            pred = self.fns["pred"](v, vt - v, p) if self.bounded else pred_d
            ft = self.fns["f"](vt, p)
            good = ca.logic_and(pred > 0, ft < f)
            rho = (f - ft) / pred
            v = ca.if_else(good, vt, v)
            lam = ca.if_else(good, lam * ca.fmax(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), lam * nu)
            nu = ca.if_else(good, 2.0, 2.0 * nu)
        return v


# --- the compiled law ---------------------------------------------------------------------


@dataclass
class CompiledRun:
    """One compiled run, truncated at divergence like :func:`codesign.simulate.simulate`:
    ``x`` (K+1)×nx, ``u``, ``s`` K×nu, ``telemetry`` name → K values."""

    x: np.ndarray
    u: np.ndarray
    s: np.ndarray
    telemetry: dict[str, np.ndarray]
    status: str
    stop_step: int | None


class CompiledImsmc:
    """Algorithm 1 + plant for one (nominal model, IMSMC config, K): ``step_function``,
    ``loop_function`` (K steps, ``mapaccum``), ``batch(M)`` (``map`` over M runs).

    Inputs of the loop: ``x0`` (nx), ``a`` = vec(A + DΔE) (nx², column-major), ``fseq``
    (nx×K, the disturbance f(0…K−1)). Outputs: ``y`` (ny×K, rows :attr:`rows`) and
    ``x_final``. Only ``gauss-newton`` and ``lm`` on least-squares formulations compile; any
    other solver is a :class:`CodesignError`.
    """

    def __init__(
        self,
        model: NominalModel,
        config: ImsmcConfig,
        steps: int,
        iters: int | None = None,
        codegen: bool | None = None,
        threads: int = 2,
    ) -> None:
        if config.solver not in COMPILED_SOLVERS:
            raise CodesignError(
                f"compiled: imsmc.solver {config.solver!r} has no compiled form "
                f"(compiled: {', '.join(COMPILED_SOLVERS)})"
            )
        self.model, self.config, self.steps = model, config, int(steps)
        self.codegen, self.threads = codegen, threads
        self.problem = build_problem(model, config.N, config.formulation, config.formulation_params)
        self.layout = lay = self.problem.layout
        self.options = merge_options(solver_plugin(config.solver), config.solver_options)
        fixed = int(self.options["fixed_iters"])
        self.iters = int(iters) if iters else (fixed if fixed > 0 else DEFAULT_ITERS[config.solver])
        self.G0 = resolve_surface(model, config.G0, "imsmc.G0", solver=config.lmi_solver)
        self.w0 = lay.pack_w(np.zeros(lay.N), self.G0, config.mu0_init)
        self.clips = self.problem.spec.clip_mu0
        names = ("full", "LG", "L") if self.clips else ("full", "L")
        self.solves = {
            n: UnrolledSolve(self.problem.subproblems[n], config.solver, self.options, self.iters)
            for n in names
        }
        nx, nu, N = lay.nx, lay.nu, lay.N
        self.rows: dict[str, slice] = {}
        start = 0
        for name, n in (("x", nx), ("u", nu), ("s", nu), ("G", lay.nG), ("L", N), ("varpi", nu),
                        *((f, 1) for f in _FLAGS)):
            self.rows[name] = slice(start, start + n)
            start += n
        self.ny = start
        # state z = (x, X(k) , X(k−1), U(k−1), w, ϖ1, s(k−1), first)
        self._z_sizes = (("x", nx), ("Xk", nx * N), ("Xkm1", nx * N), ("Ukm1", nu * N),
                         ("w", lay.nw), ("varpi", nu), ("s_prev", nu), ("first", 1))
        self.nz = sum(n for _, n in self._z_sizes)
        self._batches: dict[int, ca.Function] = {}

    # ---- one step
    def _split_z(self, z: ca.MX) -> dict[str, ca.MX]:
        out, start = {}, 0
        for name, n in self._z_sizes:
            out[name] = z[start : start + n]
            start += n
        return out

    def _branch_full(self) -> ca.Function:
        """Outside the band: full solve, μ0 rule, LG re-solve. ``(p, w_prev) → (w, ok,
        mu_raw, clipped, resolved, G_tried, failed_sub)``."""
        cfg, lay = self.config, self.layout
        p, w_prev = ca.MX.sym("p", lay.np), ca.MX.sym("w", lay.nw)
        i_mu, sl_G, sl_w = lay.w_slices()["mu0"].start, lay.w_slices()["G"], lay.p_slices()["wfix"]
        full = self.solves["full"]
        v0 = full.sub.free
        v_start = w_prev[v0.tolist()] if cfg.init == "warm" else ca.MX.zeros(v0.size)
        v, _, ok = full.function(v_start, p)
        w = full.expand(v, p)
        tried = ca.if_else(_finite(v), ca.mmax(ca.fabs(w[sl_G])), 0)
        mu_raw = w[i_mu]
        failed = ca.if_else(ok, 0, 2)
        clipped = resolved = ca.MX(0)
        if self.clips:
            mu = ca.if_else(mu_raw >= 1.0, 0.99, ca.if_else(mu_raw <= 0.0, 0.01, mu_raw))
            clipped = ca.logic_and(ok, ca.logic_or(mu_raw >= 1.0, mu_raw <= 0.0))
            resolved = ok if cfg.resolve == "always" else clipped
            w_c = ca.vertcat(w[:i_mu], mu, w[i_mu + 1 :])
            p2 = ca.vertcat(p[: sl_w.start], w_c, p[sl_w.stop :])
            lg = self.solves["LG"]
            # the LG solve runs only when it is needed (a Switch, not an if_else)
            q = ca.MX.sym("q", lay.np)
            wq = q[sl_w]
            v_lg, _, ok_lg = lg.function(wq[lg.sub.free.tolist()], q)
            w_lg = lg.expand(v_lg, q)
            tried_lg = ca.if_else(_finite(v_lg), ca.mmax(ca.fabs(w_lg[sl_G])), 0)
            f_lg = ca.Function("lg_solve", [q], [w_lg, ok_lg, tried_lg])
            f_skip = ca.Function("lg_skip", [q], [q[sl_w], 1, 0])
            sw = ca.Function.if_else("lg_switch", f_lg, f_skip)
            w_r, ok_r, tried_r = sw(resolved, p2)
            w = ca.if_else(resolved, w_r, w)
            failed = ca.if_else(ok, ca.if_else(ok_r, 0, 3), 2)
            ok = ca.logic_and(ok, ok_r)
            tried = ca.fmax(tried, tried_r)
            mu_raw = ca.if_else(failed == 2, math.nan, mu_raw)
        else:
            mu_raw = ca.if_else(ok, mu_raw, math.nan)
        return ca.Function(
            "branch_full", [p, w_prev], [w, ok, mu_raw, clipped, resolved, tried, failed]
        )

    def _branch_band(self) -> ca.Function:
        """Inside the band: G, μ0 kept, the L solve. Same outputs as :meth:`_branch_full`."""
        lay = self.layout
        p, w_prev = ca.MX.sym("p", lay.np), ca.MX.sym("w", lay.nw)
        sol = self.solves["L"]
        free = sol.sub.free
        v_start = w_prev[free.tolist()] if self.config.init == "warm" else ca.MX.zeros(free.size)
        v, _, ok = sol.function(v_start, p)
        w = sol.expand(v, p)
        return ca.Function(
            "branch_band", [p, w_prev], [w, ok, math.nan, 0, 0, 0, ca.if_else(ok, 0, 1)]
        )

    @cached_property
    def step_function(self) -> ca.Function:
        """``(z, f(k), a) → (z_next, y)``: one step of Algorithm 1 and the plant."""
        cfg, lay, model = self.config, self.layout, self.model
        nx, nu, n1, N = lay.nx, lay.nu, lay.n1, lay.N
        z, fk, a = ca.MX.sym("z", self.nz), ca.MX.sym("f", nx), ca.MX.sym("a", nx * nx)
        st = self._split_z(z)
        x, w_prev = st["x"], st["w"]
        Xk = ca.vertcat(x, st["Xk"][: nx * (N - 1)])  # Algorithm 1 step 5 for the new state
        Xkm1 = st["Xk"]
        sl = lay.w_slices()
        G = ca.reshape(w_prev[sl["G"]], nu, n1)
        zt = ca.mtimes(ca.DM(model.rf.T), x)
        s = ca.mtimes(G, zt[:n1]) + zt[n1:]
        mu_prev = w_prev[sl["mu0"]]
        sgn_prev = ca.if_else(st["s_prev"] > 0, 1, -1)
        dev = s - ((1.0 - mu_prev) * st["s_prev"] - cfg.xiT * sgn_prev)
        varpi = ca.if_else(st["first"] > 0, st["varpi"], st["varpi"] + dev)
        p = ca.vertcat(Xk, Xkm1, st["Ukm1"], s, varpi, cfg.xiT, w_prev)
        assert p.numel() == lay.np
        in_band = ca.sqrt(ca.sumsqr(s)) <= cfg.Omega
        branch = ca.Function.if_else("band_switch", self._branch_band(), self._branch_full())
        w_new, ok, mu_raw, clipped, resolved, tried, failed = branch(in_band, p, w_prev)
        w = ca.if_else(ok, w_new, w_prev)  # fallback: keep the previous (L, G, μ0)
        u, _, _, J = self.problem.functions["law"](w, p)
        Ukm1 = ca.vertcat(u, st["Ukm1"][: nu * (N - 1)])
        x_next = ca.mtimes(ca.reshape(a, nx, nx), x) + ca.mtimes(ca.DM(model.B), u) + fk
        z_next = ca.vertcat(x_next, Xk, Xkm1, Ukm1, w, varpi, s, 0)
        n_solves = ca.if_else(in_band, 1, 1 + resolved)
        flags = {
            "mu0_raw": mu_raw, "mu0": w[sl["mu0"]], "J": J, "iters": self.iters * n_solves,
            "in_band": in_band, "fallback": 1 - ok, "clipped": clipped, "resolved": resolved,
            "G_tried": tried, "failed_sub": failed,
        }
        y = ca.vertcat(x, u, s, w[sl["G"]], w[sl["L"]], varpi, *(flags[f] for f in _FLAGS))
        return ca.Function("imsmc_step", [z, fk, a], [z_next, y], ["z", "f", "a"], ["z_next", "y"])

    def z0(self, x0: ca.MX | np.ndarray) -> ca.MX:
        """The state before step 0: empty data table, w = (0, G(0), μ0_init), ϖ1 = 0."""
        lay = self.layout
        windows = ca.MX.zeros(2 * lay.nx * lay.N + lay.nu * lay.N)
        return ca.vertcat(x0, windows, ca.DM(self.w0), ca.MX.zeros(2 * lay.nu), 1)

    @cached_property
    def loop_symbolic(self) -> ca.Function:
        """``(x0, a, fseq) → (y, x_final)`` over K steps (``mapaccum`` of the step), in the
        CasADi VM."""
        nx, K = self.layout.nx, self.steps
        x0, a, fseq = ca.MX.sym("x0", nx), ca.MX.sym("a", nx * nx), ca.MX.sym("fseq", nx, K)
        acc = self.step_function.mapaccum("imsmc_acc", K)
        Z, Y = acc(self.z0(x0), fseq, ca.repmat(a, 1, K))
        return ca.Function(
            f"imsmc_loop_{K}", [x0, a, fseq], [Y, Z[:nx, -1]], ["x0", "a", "fseq"], ["y", "x_final"]
        )

    @cached_property
    def loop_function(self) -> ca.Function:
        """:attr:`loop_symbolic`, compiled to C when a compiler is there (``codegen``)."""
        return compile_function(self.loop_symbolic, self.codegen)

    def batch(self, M: int) -> ca.Function:
        """``loop_function.map(M, "thread", threads)``: inputs ``x0`` nx×M, ``a`` nx²×M,
        ``fseq`` nx×(K·M); output ``y`` ny×(K·M), ``x_final`` nx×M."""
        if M not in self._batches:
            self._batches[M] = self.loop_function.map(M, "thread", max(1, self.threads))
        return self._batches[M]

    # ---- numeric runs
    def run_many(
        self, x0s: np.ndarray, a_s: np.ndarray, fseqs: np.ndarray, block: int = 256,
        divergence: float = DIVERGENCE_THRESHOLD,
    ) -> list[CompiledRun]:
        """Runs for ``x0s`` (M×nx), ``a_s`` (M×nx², vec column-major), ``fseqs`` (M×nx×K)."""
        M, nx, K = len(x0s), self.layout.nx, self.steps
        out: list[CompiledRun] = []
        for start in range(0, M, block):
            m = min(block, M - start)
            fn = FastFunction(self.batch(m))
            sl = slice(start, start + m)
            fs = np.ascontiguousarray(np.transpose(fseqs[sl], (0, 2, 1))).reshape(-1)
            y, xf = fn(x0s[sl].reshape(-1), a_s[sl].reshape(-1), fs)
            y = y.reshape(self.ny, K, m, order="F")  # run i is columns i·K … i·K + K − 1
            xf = np.asarray(xf).reshape(nx, m, order="F")
            for i in range(m):
                out.append(self._unpack(y[:, :, i], xf[:, i], divergence))
        return out

    def _unpack(self, y: np.ndarray, x_final: np.ndarray, divergence: float) -> CompiledRun:
        r = self.rows
        x = np.vstack([y[r["x"]].T, x_final[None, :]])
        norms = np.linalg.norm(x[1:], axis=1)
        bad = np.nonzero(~np.isfinite(x[1:]).all(axis=1) | (norms > divergence))[0]
        stop = int(bad[0]) + 1 if bad.size else None
        K = stop if stop is not None else y.shape[1]
        tel = {name: y[r[name]][0, :K].copy() for name in _FLAGS}
        tel["G"], tel["L"] = y[r["G"]][:, :K].T.copy(), y[r["L"]][:, :K].T.copy()
        tel["varpi"] = y[r["varpi"]][:, :K].T.copy()
        return CompiledRun(
            x=x[: K + 1].copy(), u=y[r["u"]][:, :K].T.copy(), s=y[r["s"]][:, :K].T.copy(),
            telemetry=tel, status="ok" if stop is None else "diverged", stop_step=stop,
        )

    def run(self, plant: Plant, x0: np.ndarray, divergence: float = DIVERGENCE_THRESHOLD) -> CompiledRun:
        """One run on ``plant`` (its Δ and disturbance) from ``x0``."""
        return self.run_many(
            np.asarray(x0, float)[None, :], plant.A_true.ravel(order="F")[None, :],
            disturbance_sequence(plant, self.steps)[None], block=1, divergence=divergence,
        )[0]

    def summary(self, run: CompiledRun) -> dict[str, Any]:
        """The Python controller's ``summary()`` keys, from the compiled telemetry (status
        ``<sub>:nonfinite`` is the only failure a fixed-count solve has)."""
        t = run.telemetry
        codes, n = np.unique(t["failed_sub"].astype(int), return_counts=True)
        counts = {
            ("ok" if c == 0 else f"{_FAILED_SUB[int(c)]}:nonfinite"): int(m)
            for c, m in zip(codes, n, strict=True)
        }
        G = t["G"]
        return {
            "fallback_steps": int(t["fallback"].sum()),
            "in_band_steps": int(t["in_band"].sum()),
            "mu0_clipped_steps": int(t["clipped"].sum()),
            "resolve_steps": int(t["resolved"].sum()),
            "status_counts": dict(sorted(counts.items())),
            "solver_iterations": int(t["iters"].sum()),
            "max_abs_G": float(np.abs(G).max()) if G.size else 0.0,
            "max_abs_G_tried": float(t["G_tried"].max()) if G.size else 0.0,
            "final_G": (G[-1] if len(G) else self.w0[self.layout.w_slices()["G"]])
            .reshape(self.layout.nu, self.layout.n1, order="F").tolist(),
            "final_mu0": float(t["mu0"][-1]) if len(G) else float(self.config.mu0_init),
            "compiled_iters": self.iters,
        }


def disturbance_sequence(plant: Plant, steps: int) -> np.ndarray:
    """``f(0…K−1)`` as an nx×K array (the sum of the windows active at each step)."""
    f = np.zeros((plant.nx, steps))
    for w in plant.disturbance:
        if w.start < steps:
            f[:, w.start : min(w.stop, steps - 1) + 1] += np.asarray(w.value)[:, None]
    return f


# --- the sweep engine ---------------------------------------------------------------------

_CACHE: dict[str, CompiledImsmc] = {}  # per process: one compiled law per structural key


def _structure_key(table: Mapping[str, Any]) -> str:
    """What decides the compiled Function: the run table without Δ, x(0), disturbance."""
    rest = {k: v for k, v in table.items() if k not in ("delta", "x0", "disturbance")}
    return hashlib.sha256(json.dumps(rest, sort_keys=True, default=str).encode()).hexdigest()


def _python_result(base: Mapping[str, Any], config: Mapping[str, Any]) -> dict[str, Any]:
    from codesign.sweep.executors import run_one

    r = run_one(base, ("", dict(config)))
    return {"status": r["status"], "metrics": r["metrics"], "error": r["error"], "engine": "python"}


def _variant(study: Any, table: Mapping[str, Any]) -> tuple[Plant, np.ndarray]:
    """The plant and x(0) of a run that differs from ``study`` only in Δ, x(0) and the
    disturbance (what :func:`_structure_key` leaves out), without rebuilding the study."""
    plant = study.plant
    delta = as_matrix(table.get("delta", 0.0), "delta", plant.delta.shape)
    x0 = as_matrix(table["x0"], "x0", (plant.nx, 1)).ravel()
    windows = tuple(
        DisturbanceWindow(int(w["start"]), int(w["stop"]),
                          tuple(float(v) for v in np.ravel(w["value"])))
        for w in table.get("disturbance", [])
    )
    return dataclasses.replace(plant, delta=delta, disturbance=windows), x0


def _failed(exc: BaseException) -> dict[str, Any]:
    lines = str(exc).strip().splitlines()
    return {"status": "failed", "metrics": None,
            "error": f"{type(exc).__name__}: {lines[0] if lines else ''}"[:500]}


def run_batch(base: dict[str, Any], configs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The ``--engine compiled`` contract (:func:`codesign.sweep.executors.run_chunk`): one
    dict per config, in order, with ``status`` (ok | diverged | failed), ``metrics`` (the keys
    of :func:`codesign.metrics.compute_metrics` plus the IMSMC summary counters), ``error``
    and ``engine``. Configs of ``imsmc`` with ``gauss-newton`` or ``lm`` run compiled, grouped
    by everything but Δ, x(0) and the disturbance (one study build and one compiled Function
    per group, cached in the process); any other config (another controller, IPOPT, SQP) runs
    on the Python engine, one by one (``"engine": "python"``)."""
    from codesign.study import build_study
    from codesign.sweep.grid import run_table

    results: list[dict[str, Any] | None] = [None] * len(configs)
    groups: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    for i, cfg in enumerate(configs):
        try:
            table = run_table(base, cfg)
            groups.setdefault(_structure_key(table), []).append((i, table))
        except Exception as exc:  # a config that cannot be built is a failed row, not a lost batch
            results[i] = _failed(exc)
    for key, members in groups.items():
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                study = build_study(members[0][1], warn=False)
                params = parse_params(
                    ImsmcConfig, study.controller_params.get("imsmc"), prefix="imsmc"
                )
                realism = study.simulator.u_max is not None or study.simulator.noise_std is not None
                # the compiled loop has no saturation or noise: such runs go to the python engine
                if study.controllers[0] != "imsmc" or params.solver not in COMPILED_SOLVERS or realism:
                    for i, _ in members:
                        results[i] = _python_result(base, configs[i])
                    continue
                if key not in _CACHE:
                    _CACHE[key] = CompiledImsmc(study.plant.nominal(), params, study.steps)
            law = _CACHE[key]
        except Exception as exc:
            for i, _ in members:
                results[i] = _failed(exc)
            continue
        runs_in: list[tuple[int, Plant, np.ndarray]] = []
        for i, table in members:
            try:
                runs_in.append((i, *_variant(study, table)))
            except Exception as exc:
                results[i] = _failed(exc)
        try:
            with np.errstate(all="ignore"):
                runs = law.run_many(
                    np.array([x0 for _, _, x0 in runs_in]).reshape(-1, law.layout.nx),
                    np.array([pl.A_true.ravel(order="F") for _, pl, _ in runs_in]),
                    np.array([disturbance_sequence(pl, law.steps) for _, pl, _ in runs_in]),
                    divergence=study.divergence,
                )
        except Exception as exc:
            for i, _, _ in runs_in:
                results[i] = _failed(exc)
            continue
        for (i, plant, _), run in zip(runs_in, runs, strict=True):
            metrics = compute_metrics(run.x, run.u, run.s, plant.disturbance, study.metrics,
                                      run.status, run.stop_step)
            metrics.update(law.summary(run))
            results[i] = {"status": run.status, "metrics": metrics, "error": None,
                          "engine": "compiled"}
    return [r if r is not None else _failed(RuntimeError("not run")) for r in results]


def configs_for(base: Mapping[str, Any], deltas: Sequence[float], x0s: Sequence[Sequence[float]],
                controller: str = "imsmc") -> list[dict[str, Any]]:
    """Run configs (the sweep's shape) for every Δ × x(0), e.g. for a Monte Carlo benchmark."""
    return [
        {"study": base.get("name", "study"), "base": "", "controller": controller,
         "delta": float(d), "x0": [float(v) for v in x0], "disturbance_scale": 1.0, "set": {}}
        for d in deltas for x0 in x0s
    ]
