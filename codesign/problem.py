"""The per-step co-design problem of Algorithm 1, built symbolically in CasADi once.

At step ``k`` the IMSMC law (UBS-15/UBS-16) depends on the decision vector

    w = (L, vec G(k+1), μ0)            L ∈ R^N, G ∈ R^{nu×(nx−nu)} (column-major vec, the
                                        paper's col{G^(1), …}), μ0 = μ̄(k)T

and on the data of the step, carried by one parameter vector ``p`` (see :class:`Layout`)::

    p = (vec X(k), vec X(k−1), vec U(k−1), s(k), ϖ1(k−1), ξT, w_fixed)

``w_fixed`` holds values for the entries of ``w`` a sub-problem keeps fixed (μ0 in the
re-solve of Algorithm 1 step 2; G and μ0 in step 3); the free entries are ignored.

Surface coordinates are the plant's: ``Ḡ = [G I] T`` with ``T`` the regular-form transform
(:func:`codesign.surface.gbar`), so the law works for any plant; Box I is the case ``T = I``.
UBS-20's residual is ``r = W L − B (ḠB)⁻¹ c`` with ``W = X(k) − B (ḠB)⁻¹ Ḡ X(k)`` and
``c = μ0 s + ξT sgn s − s + ϖ1(k−1)``; ``(ḠB)⁻¹`` is always a linear solve.

A *formulation* (:mod:`codesign.formulation`) receives a :class:`SymbolicContext` and returns
a :class:`ProblemSpec` (residual and/or objective, constraints, bounds). :func:`build_problem`
turns it into CasADi Functions for the full ``w`` and for the three sub-problems of
Algorithm 1 (:data:`SUBPROBLEMS`), all built once per controller.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from codesign.plant import NominalModel

__all__ = [
    "Layout",
    "SymbolicContext",
    "ProblemSpec",
    "SubProblem",
    "CoDesignProblem",
    "FastFunction",
    "SUBPROBLEMS",
    "build_problem",
]

#: Algorithm 1's sub-problems: which blocks of ``w`` are free in each.
SUBPROBLEMS: dict[str, tuple[str, ...]] = {
    "full": ("L", "G", "mu0"),  # step 2: L(k), G(k+1), μ0(k)
    "LG": ("L", "G"),  # step 2, after clipping μ0: re-solve L, G with μ0 fixed
    "L": ("L",),  # step 3, inside the band: L alone, G and μ0 kept
}

P_FIELDS = ("Xk", "Xkm1", "Ukm1", "s", "varpi", "xiT", "wfix")


@dataclass(frozen=True)
class Layout:
    """Sizes and index maps of ``w`` and ``p``; :meth:`pack_p` is the one documented way to
    build ``p`` from a data window (matrices are vectorised column-major, as CasADi does)."""

    nx: int
    nu: int
    N: int

    @property
    def n1(self) -> int:
        return self.nx - self.nu

    @property
    def nG(self) -> int:
        return self.nu * self.n1

    @property
    def nw(self) -> int:
        return self.N + self.nG + 1

    @cached_property
    def _w_slices(self) -> dict[str, slice]:
        N, nG = self.N, self.nG
        return {"L": slice(0, N), "G": slice(N, N + nG), "mu0": slice(N + nG, N + nG + 1)}

    def p_sizes(self) -> dict[str, int]:
        nx, nu, N = self.nx, self.nu, self.N
        sizes = (nx * N, nx * N, nu * N, nu, nu, 1, self.nw)
        return dict(zip(P_FIELDS, sizes, strict=True))

    def w_slices(self) -> dict[str, slice]:
        return self._w_slices

    def p_slices(self) -> dict[str, slice]:
        return self._p_slices

    @cached_property
    def _p_slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, n in self.p_sizes().items():
            out[name] = slice(start, start + n)
            start += n
        return out

    @property
    def np(self) -> int:
        return sum(self.p_sizes().values())

    def free_indices(self, blocks: Sequence[str]) -> np.ndarray:
        sl = self.w_slices()
        return np.concatenate([np.arange(self.nw)[sl[b]] for b in blocks])

    def pack_w(self, L: Any, G: Any, mu0: float) -> np.ndarray:
        """``w = (L, vec G, μ0)``, ``vec`` column-major."""
        G = np.asarray(G, dtype=float).reshape(self.nu, self.n1)
        return np.concatenate(
            [np.asarray(L, dtype=float).ravel(), G.ravel(order="F"), [float(mu0)]]
        )

    def unpack_w(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``(L, G, μ0)`` from ``w``."""
        sl = self.w_slices()
        G = np.asarray(w[sl["G"]]).reshape(self.nu, self.n1, order="F")
        return np.asarray(w[sl["L"]]), G, float(w[sl["mu0"]][0])

    def pack_p(
        self,
        Xk: np.ndarray,
        Xkm1: np.ndarray,
        Ukm1: np.ndarray,
        s: np.ndarray,
        varpi: np.ndarray,
        xiT: float,
        w_fixed: np.ndarray,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """``p`` from ``X(k)`` (nx×N, first column ``x(k)``), ``X(k−1)`` (nx×N), ``U(k−1)``
        (nu×N), ``s(k)``, ``ϖ1(k−1)``, ``ξT`` and ``w_fixed`` (length nw). Writes into ``out``
        when given (no allocation on the hot path)."""
        p = np.empty(self.np) if out is None else out
        sl = self.p_slices()
        p[sl["Xk"]] = np.asarray(Xk).ravel(order="F")
        p[sl["Xkm1"]] = np.asarray(Xkm1).ravel(order="F")
        p[sl["Ukm1"]] = np.asarray(Ukm1).ravel(order="F")
        p[sl["s"]] = s
        p[sl["varpi"]] = varpi
        p[sl["xiT"]] = xiT
        p[sl["wfix"]] = w_fixed
        return p

    def push_state(self, p: np.ndarray, x: np.ndarray) -> None:
        """In place, the data-table update of Algorithm 1 step 5 for a new state: ``X(k−1) ←
        X(k)``, ``X(k) ← [x, X(k)[:, :−1]]``. With :meth:`push_input` it keeps ``p`` equal to
        :meth:`pack_p` of the current windows without re-packing (the controller's hot path)."""
        sl, nx = self._p_slices, self.nx
        xk = p[sl["Xk"]]
        p[sl["Xkm1"]] = xk
        xk[nx:] = xk[:-nx].copy()
        xk[:nx] = x

    def push_input(self, p: np.ndarray, u: np.ndarray) -> None:
        """In place: ``U ← [u, U[:, :−1]]`` (the input just applied becomes ``u(k−1)``)."""
        uk, nu = p[self._p_slices["Ukm1"]], self.nu
        uk[nu:] = uk[:-nu].copy()
        uk[:nu] = u


@dataclass(frozen=True)
class SymbolicContext:
    """What a formulation may use, all CasADi ``SX`` except the plant matrices (numpy, plant
    coordinates) and ``params`` (the formulation's frozen dataclass).

    Decision variables: ``w`` and its blocks ``L`` (N×1), ``G`` (nu×n1), ``mu0`` (1×1).
    Data: ``Xk``, ``Xkm1``, ``Ukm1``, ``x`` (= first column of ``Xk``), ``s``, ``varpi``
    (ϖ1(k−1)), ``xiT``, ``sgn_s`` (the paper's sgn, ``sgn 0 = −1``).
    Helper expressions in ``w``: ``Gbar`` = [G I]T, ``GbarB``, ``c`` (UBS-20's bracket),
    ``W``, ``r_paper`` (UBS-20's residual), ``dx`` = x − X(k−1)L, ``du`` (UBS-15),
    ``u`` (UBS-16), ``x_next`` = X(k)L + A δx + B δu (UBS-14 with ΔA = 0, the nominal
    prediction), ``Xi_known`` = (A − B(ḠB)⁻¹ḠA) δx (the known part of UBS-19's Ξ), so that
    ``x_next = r_paper + Xi_known``.
    ``model``: the nominal model itself, for formulations that design something offline from it
    (a reference surface, a Lemma 1 certificate).

    Attributes
    ----------
    layout : Layout
        Sizes and slices of ``w`` and ``p``.
    params : dataclass
        The formulation's parameters.
    w, L, G, mu0 : casadi.SX
        Decision variables and their blocks.
    p : casadi.SX
        The parameter vector (data of step k).
    Xk, Xkm1, Ukm1 : casadi.SX
        Data tables ``X(k)``, ``X(k−1)``, ``U(k−1)``.
    x, s, varpi, xiT, sgn_s : casadi.SX
        ``x(k)``, ``s(k)``, ``ϖ1(k−1)``, ``ξT``, ``sgn s(k)``.
    A, B, D, E, T : ndarray
        Plant matrices and the regular-form transform.
    Gbar, GbarB, c, W, r_paper : casadi.SX
        ``[G I]T``, ``ḠB``, UBS-20's bracket, ``W``, UBS-20's residual.
    dx, du, u, x_next, Xi_known : casadi.SX
        ``δx``, ``δu`` (UBS-15), ``u`` (UBS-16), the nominal prediction, the known part of Ξ.
    model : NominalModel
        The nominal model.
    """

    layout: Layout
    params: Any
    w: ca.SX
    L: ca.SX
    G: ca.SX
    mu0: ca.SX
    p: ca.SX
    Xk: ca.SX
    Xkm1: ca.SX
    Ukm1: ca.SX
    x: ca.SX
    s: ca.SX
    varpi: ca.SX
    xiT: ca.SX
    sgn_s: ca.SX
    A: np.ndarray
    B: np.ndarray
    D: np.ndarray
    E: np.ndarray
    T: np.ndarray
    Gbar: ca.SX
    GbarB: ca.SX
    c: ca.SX
    W: ca.SX
    r_paper: ca.SX
    dx: ca.SX
    du: ca.SX
    u: ca.SX
    x_next: ca.SX
    Xi_known: ca.SX
    model: NominalModel

    def surface(self, spec: Any, field: str, solver: str = "SCS") -> np.ndarray:
        """A surface ``G`` (nu × n1) for this plant from a parameter value.

        Parameters
        ----------
        spec : str or array_like
            ``"lmi"``, ``"paper"``, ``"zero"`` or a matrix (:func:`codesign.surface.resolve_surface`).
        field : str
            The parameter's name, for error messages.
        solver : str, optional
            cvxpy solver for ``"lmi"``.

        Returns
        -------
        ndarray, shape (nu, n1)
            The surface.
        """
        from codesign.surface import resolve_surface

        return resolve_surface(self.model, spec, field, solver=solver)

    def bounds(
        self,
        L: tuple[float, float] | None = None,
        G: tuple[float, float] | None = None,
        mu0: tuple[float, float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds ``(lbw, ubw)`` on ``w`` from per-block ``(lo, hi)``; unset blocks are free.

        Parameters
        ----------
        L, G, mu0 : tuple of float, optional
            ``(lo, hi)`` for every entry of that block.

        Returns
        -------
        lbw, ubw : ndarray
            Bounds of length nw.
        """
        lb, ub = np.full(self.layout.nw, -np.inf), np.full(self.layout.nw, np.inf)
        for name, pair in (("L", L), ("G", G), ("mu0", mu0)):
            if pair is not None:
                sl = self.layout.w_slices()[name]
                lb[sl], ub[sl] = pair
        return lb, ub


@dataclass(frozen=True)
class ProblemSpec:
    """What a formulation returns.

    Parameters
    ----------
    residual : casadi.SX, optional
        A vector; least-squares solvers minimise ``‖residual‖²``.
    objective : casadi.SX, optional
        A scalar for general solvers; ``None`` for pure least squares (the objective is then
        ``‖residual‖²``). Giving one makes the problem non-least-squares: Gauss-Newton and LM
        refuse it.
    g : casadi.SX, optional
        General constraints ``lbg ≤ g(w, p) ≤ ubg``.
    lbg, ubg : float or array_like, optional
        Their bounds.
    lbw, ubw : ndarray, optional
        Box bounds on the full ``w`` (length nw; ``None`` = free).
    clip_mu0 : bool, optional
        Apply Algorithm 1's μ0 rule (≥ 1 → 0.99, ≤ 0 → 0.01, then re-solve L, G).
    feasibility_tol : float, optional
        When set, the constraints and bounds are hard: a returned point that violates them by
        more than this is a failed solve (status ``infeasible``, the step falls back). Use it
        when a penalty method's near-miss would break what the constraint guarantees
        (``certified``).
    description : str, optional
        One line for metrics.json.
    """

    residual: ca.SX | None = None
    objective: ca.SX | None = None
    g: ca.SX | None = None
    lbg: Any = -np.inf
    ubg: Any = np.inf
    lbw: np.ndarray | None = None
    ubw: np.ndarray | None = None
    clip_mu0: bool = True
    feasibility_tol: float | None = None
    description: str = ""


class FastFunction:
    """Evaluate a CasADi Function on numpy vectors through its zero-copy buffer.

    A plain ``Function`` call from Python costs ~50 µs (DM conversion); the buffer costs
    well under a microsecond. Outputs are dense and returned as views into buffers that the
    next call overwrites: copy what you keep. Matrices come back ``(rows, cols)``.
    """

    def __init__(self, f: ca.Function) -> None:
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense():
                raise ValueError(f"FastFunction: output {i} of {f.name()} is not dense; densify it")
        self.function = f
        self._in = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._out = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._shape = [f.size_out(i) for i in range(f.n_out())]
        self._buf, self._eval = f.buffer()
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))
        self._views = [
            a if shape[1] == 1 else a.reshape(shape, order="F")
            for a, shape in zip(self._out, self._shape, strict=True)
        ]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for buf, a in zip(self._in, args, strict=True):
            buf[:] = a
        self._eval()
        return self._views


def _dense_function(
    name: str, inputs: list[ca.SX], outputs: list[ca.SX], names_in: list[str], names_out: list[str]
) -> ca.Function:
    return ca.Function(name, inputs, [ca.densify(o) for o in outputs], names_in, names_out)


@dataclass
class SubProblem:
    """One of Algorithm 1's sub-problems: ``v`` = the free entries of ``w``, the others read
    from ``p``'s ``w_fixed``. Holds the symbolic pieces (solvers build their own Functions
    from them, once) and ready Functions ``residual(v, p)``, ``residual_jacobian(v, p) →
    (r, ∂r/∂v)``, ``objective(v, p)``."""

    name: str
    blocks: tuple[str, ...]
    layout: Layout
    free: np.ndarray
    v: ca.SX
    p: ca.SX
    w_of_v: ca.SX
    residual: ca.SX | None
    objective: ca.SX
    g: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    lbv: np.ndarray
    ubv: np.ndarray
    least_squares: bool
    formulation: str
    functions: dict[str, ca.Function] = field(default_factory=dict)

    @property
    def nv(self) -> int:
        return int(self.free.size)

    @property
    def has_bounds(self) -> bool:
        return bool(np.any(np.isfinite(self.lbv)) or np.any(np.isfinite(self.ubv)))

    @property
    def has_constraints(self) -> bool:
        return self.g.numel() > 0

    def expand(self, v: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The full ``w``: ``w_fixed`` from ``p`` with the free entries replaced by ``v``."""
        w = np.array(p[self.layout.p_slices()["wfix"]], dtype=float)
        w[self.free] = v
        return w

    def restrict(self, w: np.ndarray) -> np.ndarray:
        return np.asarray(w, dtype=float)[self.free]


@dataclass
class CoDesignProblem:
    """The built problem: the formulation's spec, Functions on the full ``w`` and the three
    sub-problems. Full-``w`` Functions (all ``(w, p)`` inputs, dense outputs):

    - ``residual``: ``r`` (only when the formulation gives one);
    - ``residual_jacobian``: ``(r, ∂r/∂w)``;
    - ``objective``: ``J``; ``objective_derivatives``: ``(J, ∇J, ∇²J)`` (CasADi AD);
    - ``constraints``: ``g``;
    - ``law``: ``(u, δx, δu, J)`` — UBS-16, UBS-15 and the objective at ``w``.
    """

    layout: Layout
    model: NominalModel
    formulation: str
    params: Any
    spec: ProblemSpec
    context: SymbolicContext
    lbw: np.ndarray
    ubw: np.ndarray
    functions: dict[str, ca.Function]
    subproblems: dict[str, SubProblem]

    def pack_p(self, *args: Any, **kwargs: Any) -> np.ndarray:
        """:meth:`Layout.pack_p`."""
        return self.layout.pack_p(*args, **kwargs)


def _sgn(s: ca.SX) -> ca.SX:
    """The paper's sgn (``sgn 0 = −1``), elementwise; ``s`` is data so it has no derivative."""
    return ca.if_else(s > 0, 1, -1)


def make_context(model: NominalModel, N: int, params: Any = None) -> SymbolicContext:
    """The symbols and UBS-14..UBS-20 helper expressions for ``model`` and window ``N``."""
    lay = Layout(model.nx, model.nu, N)
    nx, nu, n1 = lay.nx, lay.nu, lay.n1
    w = ca.SX.sym("w", lay.nw)
    p = ca.SX.sym("p", lay.np)
    ws, ps = lay.w_slices(), lay.p_slices()
    L = w[ws["L"]]
    G = ca.reshape(w[ws["G"]], nu, n1)
    mu0 = w[ws["mu0"]]
    Xk = ca.reshape(p[ps["Xk"]], nx, N)
    Xkm1 = ca.reshape(p[ps["Xkm1"]], nx, N)
    Ukm1 = ca.reshape(p[ps["Ukm1"]], nu, N)
    s, varpi, xiT = p[ps["s"]], p[ps["varpi"]], p[ps["xiT"]]
    A, B, T = model.A, model.B, model.rf.T
    x = Xk[:, 0]
    sgn_s = _sgn(s)
    Gbar = ca.mtimes(ca.horzcat(G, ca.SX.eye(nu)), ca.DM(T))
    GbarB = ca.mtimes(Gbar, ca.DM(B))
    c = mu0 * s + xiT * sgn_s - s + varpi
    W = Xk - ca.mtimes(ca.DM(B), ca.solve(GbarB, ca.mtimes(Gbar, Xk)))
    r_paper = ca.mtimes(W, L) - ca.mtimes(ca.DM(B), ca.solve(GbarB, c))
    dx = x - ca.mtimes(Xkm1, L)
    du = -ca.solve(
        GbarB, c + ca.mtimes(Gbar, ca.mtimes(Xk, L)) + ca.mtimes(Gbar, ca.mtimes(ca.DM(A), dx))
    )
    u = ca.mtimes(Ukm1, L) + du
    x_next = ca.mtimes(Xk, L) + ca.mtimes(ca.DM(A), dx) + ca.mtimes(ca.DM(B), du)
    Xi_known = ca.mtimes(ca.DM(A), dx) - ca.mtimes(
        ca.DM(B), ca.solve(GbarB, ca.mtimes(Gbar, ca.mtimes(ca.DM(A), dx)))
    )
    return SymbolicContext(
        layout=lay,
        params=params,
        w=w,
        L=L,
        G=G,
        mu0=mu0,
        p=p,
        Xk=Xk,
        Xkm1=Xkm1,
        Ukm1=Ukm1,
        x=x,
        s=s,
        varpi=varpi,
        xiT=xiT,
        sgn_s=sgn_s,
        A=A,
        B=B,
        D=model.D,
        E=model.E,
        T=T,
        Gbar=Gbar,
        GbarB=GbarB,
        c=c,
        W=W,
        r_paper=r_paper,
        dx=dx,
        du=du,
        u=u,
        x_next=x_next,
        Xi_known=Xi_known,
        model=model,
    )


def _vec(value: Any, n: int, name: str) -> np.ndarray:
    arr = np.full(n, float(value)) if np.ndim(value) == 0 else np.asarray(value, dtype=float).ravel()
    if arr.size != n:
        raise ValueError(f"{name}: expected {n} entries, got {arr.size}")
    return arr


def _check_spec(
    spec: ProblemSpec, lay: Layout, name: str
) -> tuple[ca.SX, ca.SX, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if spec.residual is None and spec.objective is None:
        raise ValueError(f"formulation {name!r}: gives neither a residual nor an objective")
    r = None if spec.residual is None else ca.vec(spec.residual)
    f = ca.sumsqr(r) if spec.objective is None else spec.objective
    if f.numel() != 1:
        raise ValueError(f"formulation {name!r}: objective must be a scalar")
    g = ca.SX(0, 1) if spec.g is None else ca.vec(spec.g)
    lbg, ubg = _vec(spec.lbg, g.numel(), "lbg"), _vec(spec.ubg, g.numel(), "ubg")
    lbw = np.full(lay.nw, -np.inf) if spec.lbw is None else _vec(spec.lbw, lay.nw, "lbw")
    ubw = np.full(lay.nw, np.inf) if spec.ubw is None else _vec(spec.ubw, lay.nw, "ubw")
    return r, f, g, lbg, ubg, np.vstack([lbw, ubw])


def build_problem(
    model: NominalModel,
    N: int,
    formulation: str = "paper",
    params: Mapping[str, Any] | Any = None,
) -> CoDesignProblem:
    """Build the co-design problem once: the formulation's spec and every Function.

    ``formulation`` names a registered formulation (:mod:`codesign.formulation`);
    ``params`` is its parameter table (a mapping, validated) or an instance of its config.
    """
    from codesign.formulation import formulation_spec, parse_formulation_params

    fspec = formulation_spec(formulation)
    fparams = (
        params if isinstance(params, fspec.config) else parse_formulation_params(fspec, params)
    )
    ctx = make_context(model, N, fparams)
    spec = fspec.build(ctx)
    lay = ctx.layout
    r, f, g, lbg, ubg, bw = _check_spec(spec, lay, fspec.name)
    w, p = ctx.w, ctx.p
    funcs: dict[str, ca.Function] = {}
    if r is not None:
        funcs["residual"] = _dense_function("residual", [w, p], [r], ["w", "p"], ["r"])
        funcs["residual_jacobian"] = _dense_function(
            "residual_jacobian", [w, p], [r, ca.jacobian(r, w)], ["w", "p"], ["r", "jac_r_w"]
        )
    H, grad = ca.hessian(f, w)
    funcs["objective"] = _dense_function("objective", [w, p], [f], ["w", "p"], ["J"])
    funcs["objective_derivatives"] = _dense_function(
        "objective_derivatives", [w, p], [f, grad, H], ["w", "p"], ["J", "grad_J", "hess_J"]
    )
    funcs["constraints"] = _dense_function("constraints", [w, p], [g], ["w", "p"], ["g"])
    funcs["law"] = _dense_function(
        "law", [w, p], [ctx.u, ctx.dx, ctx.du, f], ["w", "p"], ["u", "dx", "du", "J"]
    )
    wfix = p[lay.p_slices()["wfix"]]
    subs = {}
    for sub_name, blocks in SUBPROBLEMS.items():
        free = lay.free_indices(blocks)
        v = ca.SX.sym("v", free.size)
        where = {int(i): j for j, i in enumerate(free)}
        w_of_v = ca.vertcat(*[v[where[i]] if i in where else wfix[i] for i in range(lay.nw)])
        exprs = [f, g] + ([] if r is None else [r])
        out = ca.substitute(exprs, [w], [w_of_v])
        f_s, g_s = out[0], out[1]
        r_s = None if r is None else out[2]
        sp = SubProblem(
            name=sub_name,
            blocks=blocks,
            layout=lay,
            free=free,
            v=v,
            p=p,
            w_of_v=w_of_v,
            residual=r_s,
            objective=f_s,
            g=g_s,
            lbg=lbg,
            ubg=ubg,
            lbv=bw[0][free],
            ubv=bw[1][free],
            least_squares=spec.objective is None,
            formulation=fspec.name,
        )
        if r_s is not None:
            sp.functions["residual"] = _dense_function(
                f"{sub_name}_r", [v, p], [r_s], ["v", "p"], ["r"]
            )
            sp.functions["residual_jacobian"] = _dense_function(
                f"{sub_name}_rj", [v, p], [r_s, ca.jacobian(r_s, v)], ["v", "p"], ["r", "jac_r_v"]
            )
        sp.functions["objective"] = _dense_function(
            f"{sub_name}_J", [v, p], [f_s], ["v", "p"], ["J"]
        )
        subs[sub_name] = sp
    return CoDesignProblem(
        layout=lay,
        model=model,
        formulation=fspec.name,
        params=fparams,
        spec=spec,
        context=ctx,
        lbw=bw[0],
        ubw=bw[1],
        functions=funcs,
        subproblems=subs,
    )
