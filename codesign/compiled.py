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

Steps 1–6 alone are :meth:`CompiledImsmc.controller_step` ``(zc, x) → (zc_next, yc, aux)``;
the Python loop's fused step (:mod:`codesign.fused`) calls it once per step, built with
``exact=True`` (each solve the Python solver stop for stop, :mod:`codesign.unrolled`) so that
its statuses and fallbacks are the Python step's.

Set-up (problem, G(0), sub-problems, options), surface, deviation, μ0 rule and summary are the
Python loop's own (:mod:`codesign.imsmc_setup`, :mod:`codesign.reaching`). Sweeps:
:func:`codesign.sweep.compiled_engine.run_batch` (``--engine compiled``) builds on this module.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from codesign.disk_cache import cache_dir
from codesign.errors import CodesignError
from codesign.imsmc_setup import ImsmcConfig, ImsmcSetup, imsmc_summary, sliding_variable
from codesign.plant import NominalModel, Plant
from codesign.problem import FastFunction
from codesign.reaching import clip_mu0, deviation, mu0_out_of_range
from codesign.simulate import DIVERGENCE_THRESHOLD
from codesign.unrolled import STATUSES, UnrolledSolve, finite

__all__ = [
    "DEFAULT_ITERS",
    "COMPILED_SOLVERS",
    "CompiledImsmc",
    "CompiledRun",
    "compile_function",
    "c_compiler",
    "disturbance_sequence",
]

#: the most iterations per sub-solve when the config asks for an adaptive solver
#: (fixed_iters = 0): the compiled solve then stops at the common stationarity criterion
#: like the Python solver (:mod:`codesign.unrolled`, adaptive), within this many.
DEFAULT_ITERS = {"gauss-newton": 8, "lm": 30}
COMPILED_SOLVERS = ("gauss-newton", "lm")
#: telemetry rows of the step's output ``y`` beyond x, u, s (see :attr:`CompiledImsmc.rows`)
_FLAGS = ("mu0_raw", "mu0", "J", "iters", "opt", "in_band", "fallback", "clipped", "resolved",
          "G_tried", "failed_sub")
_FAILED_SUB = {1: "L", 2: "full", 3: "LG"}  # failed_sub code → sub-problem name
_OK, _NONFINITE = STATUSES.index("ok"), STATUSES.index("nonfinite")


# --- C code generation and its cache ------------------------------------------------------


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
        exact: bool = False,
        setup: ImsmcSetup | None = None,
        compact: bool = False,
    ) -> None:
        if config.solver not in COMPILED_SOLVERS:
            raise CodesignError(
                f"compiled: imsmc.solver {config.solver!r} has no compiled form "
                f"(compiled: {', '.join(COMPILED_SOLVERS)})"
            )
        self.model, self.config, self.steps = model, config, int(steps)
        self.codegen, self.threads = codegen, threads
        self.setup = setup = setup or ImsmcSetup.build(model, config)
        self.exact = exact  # the Python solvers stop for stop (codesign.unrolled, exact)
        self.problem = setup.problem
        self.layout = lay = setup.layout
        self.options = setup.solver_options
        fixed = int(self.options["fixed_iters"])
        self.iters = int(iters) if iters else (fixed if fixed > 0 else DEFAULT_ITERS[config.solver])
        self.adaptive = not iters and fixed <= 0  # stop at the criterion, within self.iters
        self.G0 = setup.G0
        self.w0 = setup.w0
        self.clips = setup.clips
        self.solves = {
            n: UnrolledSolve(self.problem.subproblems[n], config.solver, self.options, self.iters,
                             self.adaptive, exact, compact)
            for n in setup.subproblem_names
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
        mu_raw, clipped, resolved, G_tried, failed_sub, iters, opt, codes, w_at)``: ``codes``
        the status of the (L, full, LG) solves (:data:`codesign.unrolled.STATUSES`, −1: not
        run), ``w_at`` = (code of the sub-problem (1 L, 2 full, 3 LG) whose solve last returned a
        finite point, 0: none; that point)."""
        cfg, lay = self.config, self.layout
        p, w_prev = ca.MX.sym("p", lay.np), ca.MX.sym("w", lay.nw)
        i_mu, sl_G, sl_w = lay.w_slices()["mu0"].start, lay.w_slices()["G"], lay.p_slices()["wfix"]
        full = self.solves["full"]
        v, _, ok, opt, n_it, *code = full.function(full.start(w_prev, cfg.init == "warm"), p)
        w = full.expand(v, p)
        codes = ca.vertcat(-1, self._code(ok, code), -1)
        w_at = ca.if_else(finite(v), ca.vertcat(2, w), ca.vertcat(0, w))  # (sub code, point)
        tried = ca.if_else(finite(v), ca.mmax(ca.fabs(w[sl_G])), 0)
        mu_raw = w[i_mu]
        failed = ca.if_else(ok, 0, 2)
        clipped = resolved = ca.MX(0)
        if self.clips:
            mu = clip_mu0(mu_raw)
            clipped = ca.logic_and(ok, mu0_out_of_range(mu_raw))
            resolved = ok if cfg.resolve == "always" else clipped
            w_c = ca.vertcat(w[:i_mu], mu, w[i_mu + 1 :])
            p2 = ca.vertcat(p[: sl_w.start], w_c, p[sl_w.stop :])
            lg = self.solves["LG"]
            # the LG solve runs only when it is needed (a Switch, not an if_else)
            q = ca.MX.sym("q", lay.np)
            wq = q[sl_w]
            v_lg, _, ok_lg, opt_lg, it_lg, *code_lg = lg.function(lg.start(wq, True), q)
            w_lg = lg.expand(v_lg, q)
            fin_lg = finite(v_lg)
            tried_lg = ca.if_else(fin_lg, ca.mmax(ca.fabs(w_lg[sl_G])), 0)
            f_lg = ca.Function("lg_solve", [q], [w_lg, ok_lg, tried_lg, opt_lg, it_lg,
                                                 self._code(ok_lg, code_lg), fin_lg])
            f_skip = ca.Function("lg_skip", [q], [q[sl_w], 1, 0, 0, 0, -1, 0])
            sw = ca.Function.if_else("lg_switch", f_lg, f_skip)
            w_r, ok_r, tried_r, opt_r, it_r, code_r, fin_r = sw(resolved, p2)
            codes[2] = code_r
            w_at = ca.if_else(fin_r, ca.vertcat(3, w_r), w_at)
            opt, n_it = ca.fmax(opt, opt_r), n_it + it_r  # the step's largest residual, as Python
            w = ca.if_else(resolved, w_r, w)
            failed = ca.if_else(ok, ca.if_else(ok_r, 0, 3), 2)
            ok = ca.logic_and(ok, ok_r)
            tried = ca.fmax(tried, tried_r)
            mu_raw = ca.if_else(failed == 2, math.nan, mu_raw)
        else:
            mu_raw = ca.if_else(ok, mu_raw, math.nan)
        return ca.Function(
            "branch_full", [p, w_prev],
            [w, ok, mu_raw, clipped, resolved, tried, failed, n_it, opt, codes, w_at],
        )

    def _code(self, ok: ca.MX, code: list[ca.MX]) -> ca.MX:
        """A solve's status code: its own (exact) or ok / nonfinite from ``ok``."""
        return code[0] if code else ca.if_else(ok, _OK, _NONFINITE)

    def _branch_band(self) -> ca.Function:
        """Inside the band: G, μ0 kept, the L solve. Same outputs as :meth:`_branch_full`."""
        lay = self.layout
        p, w_prev = ca.MX.sym("p", lay.np), ca.MX.sym("w", lay.nw)
        sol = self.solves["L"]
        v, _, ok, opt, n_it, *code = sol.function(sol.start(w_prev, self.config.init == "warm"), p)
        w = sol.expand(v, p)
        codes = ca.vertcat(self._code(ok, code), -1, -1)
        return ca.Function(
            "branch_band", [p, w_prev],
            [w, ok, math.nan, 0, 0, 0, ca.if_else(ok, 0, 1), n_it, opt, codes,
             ca.vertcat(finite(v), w)],
        )

    @cached_property
    def controller_step(self) -> ca.Function:
        """``(zc, x) → (zc_next, yc, aux)``: one step of Algorithm 1 (no plant). ``zc`` is the
        controller's part of the state ``z`` (all of it but ``x``), ``yc`` the rows of ``y``
        after ``x``; ``aux = (codes (L, full, LG), sub, w_at, p)``: each solve's status, the
        sub-problem and point the step's diagnostics are taken at (sub 0: none finite), and
        the step's parameter vector."""
        cfg, lay, model = self.config, self.layout, self.model
        nx, nu, N = lay.nx, lay.nu, lay.N
        zc, x = ca.MX.sym("zc", self.nz - nx), ca.MX.sym("x", nx)
        st = self._split_z(ca.vertcat(x, zc))
        w_prev = st["w"]
        Xk = ca.vertcat(x, _head(st["Xk"], nx * (N - 1)))  # Algorithm 1 step 5 for the new state
        Xkm1 = st["Xk"]
        sl = lay.w_slices()
        s = sliding_variable(w_prev, x, lay, model.rf.T)
        dev = deviation(s, st["s_prev"], w_prev[sl["mu0"]], cfg.xiT)
        varpi = ca.if_else(st["first"] > 0, st["varpi"], st["varpi"] + dev)
        # wfix and wprev (ctx.w_prev) both start as the previous step's w
        p = ca.vertcat(Xk, Xkm1, st["Ukm1"], s, varpi, cfg.xiT, w_prev, w_prev)
        assert p.numel() == lay.np
        in_band = ca.sqrt(ca.sumsqr(s)) <= cfg.Omega
        branch = ca.Function.if_else("band_switch", self._branch_band(), self._branch_full())
        w_new, ok, mu_raw, clipped, resolved, tried, failed, n_it, opt, codes, w_at = branch(
            in_band, p, w_prev)
        w = ca.if_else(ok, w_new, w_prev)  # fallback: keep the previous (L, G, μ0)
        u, _, _, J = self.problem.functions["law"](w, p)
        Ukm1 = ca.vertcat(u, _head(st["Ukm1"], nu * (N - 1)))
        zc_next = ca.vertcat(Xk, Xkm1, Ukm1, w, varpi, s, 0)
        flags = {
            "mu0_raw": mu_raw, "mu0": w[sl["mu0"]], "J": J, "iters": n_it, "opt": opt,
            "in_band": in_band, "fallback": 1 - ok, "clipped": clipped, "resolved": resolved,
            "G_tried": tried, "failed_sub": failed,
        }
        yc = ca.vertcat(u, s, w[sl["G"]], w[sl["L"]], varpi, *(flags[f] for f in _FLAGS))
        return ca.Function("imsmc_controller", [zc, x], [zc_next, yc, ca.vertcat(codes, w_at, p)],
                           ["zc", "x"], ["zc_next", "yc", "aux"])

    @cached_property
    def step_function(self) -> ca.Function:
        """``(z, f(k), a) → (z_next, y)``: one step of Algorithm 1 and the plant."""
        nx = self.layout.nx
        z, fk, a = ca.MX.sym("z", self.nz), ca.MX.sym("f", nx), ca.MX.sym("a", nx * nx)
        x = z[:nx]
        zc_next, yc, _ = self.controller_step(z[nx:], x)
        u = yc[: self.layout.nu]
        x_next = ca.mtimes(ca.reshape(a, nx, nx), x) + ca.mtimes(ca.DM(self.model.B), u) + fk
        return ca.Function("imsmc_step", [z, fk, a], [ca.vertcat(x_next, zc_next), ca.vertcat(x, yc)],
                           ["z", "f", "a"], ["z_next", "y"])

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
        counts_by_status = {
            ("ok" if c == 0 else f"{_FAILED_SUB[int(c)]}:nonfinite"): int(m)
            for c, m in zip(codes, n, strict=True)
        }
        G = t["G"]
        final_w = np.concatenate([t["L"][-1], G[-1], t["mu0"][-1:]]) if len(G) else self.w0
        counts = {"fallback_steps": t["fallback"].sum(), "in_band_steps": t["in_band"].sum(),
                  "mu0_clipped_steps": t["clipped"].sum(), "resolve_steps": t["resolved"].sum()}
        return imsmc_summary(
            self.layout, final_w, counts, counts_by_status, int(t["iters"].sum()),
            float(np.abs(G).max()) if G.size else 0.0,
            float(t["G_tried"].max()) if G.size else 0.0,
            float(np.linalg.norm(G, axis=1).max()) if G.size else 0.0,
            {"compiled_iters": self.iters, "compiled_adaptive": self.adaptive},
        )


def _head(v: ca.MX, n: int) -> ca.MX:
    """The first ``n`` entries of a column (an empty column for ``n = 0``: N = 1)."""
    return v[:n] if n else ca.MX(0, 1)


def disturbance_sequence(plant: Plant, steps: int) -> np.ndarray:
    """``f(0…K−1)`` as an nx×K array (the sum of the windows active at each step)."""
    f = np.zeros((plant.nx, steps))
    for w in plant.disturbance:
        if w.start < steps:
            f[:, w.start : min(w.stop, steps - 1) + 1] += np.asarray(w.value)[:, None]
    return f
