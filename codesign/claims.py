"""The paper's claims, each tested by a measurement with a criterion fixed in advance.

A :class:`Claim` has a ``criterion`` (text, written before any number was seen), a
``measure(runs) -> dict`` that runs what it needs through a shared :class:`RunCache`, and a
pure ``judge(measured) -> (verdict, evidence)``. Verdicts (:data:`VERDICTS`):

- ``holds``: the criterion is met;
- ``does-not-hold``: it is not (for a reconstructed baseline: *for our reconstruction*);
- ``holds-for-another-reason``: it is met, but a check shows the paper's explanation is not
  why (typically: IMSMC's zero start never leaves ``L = 0, G(k+1) = 0``, and the robust law
  with Algorithm 1's μ0 rule and ``G ≡ 0`` — no learning at all — gives the same number);
- ``not-testable``: no measurement can decide it (the evidence says why).

:func:`evaluate` returns the ledger (:class:`Entry` rows); :func:`ledger_markdown` and
:func:`ledger_json` render it. ``codesign claims`` writes ``claims.md``/``claims.json``;
``codesign reproduce`` writes them too, reusing its runs (:func:`reproduce_extra`).
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from codesign.ablation import VARIANTS, law_extent, steady_chattering, variant_overrides
from codesign.runner import ControllerRun, run_controller
from codesign.study import Study, load_study

__all__ = [
    "VERDICTS",
    "Claim",
    "Entry",
    "RunCache",
    "CLAIMS",
    "claim_ids",
    "evaluate",
    "ledger_markdown",
    "ledger_json",
    "write_ledger",
    "reproduce_extra",
]

VERDICTS = ("holds", "does-not-hold", "holds-for-another-reason", "not-testable")
HOLDS, FAILS, OTHER, UNTESTABLE = VERDICTS

CASE1, CASE2, EX2 = "example1-case1", "example1-case2", "example2"
DIST_START, DIST_STOP = 50, 95  # the burst of Section IV, k = 50 … 95
#: the robust law with Algorithm 1's μ0 rule and G ≡ 0: what IMSMC's zero start reduces to
SURROGATE = ("robust", tuple(variant_overrides(next(v for v in VARIANTS if v.name == "robust+mu0-G0"))))
MU0_RULE = ("robust", ('robust.mu0_rule="deadbeat-clipped"',))
WARM = ("imsmc", ('imsmc.init="warm"',))
RECONSTRUCTED = "for our reconstruction of the baseline (docs/baselines.md)"


class RunCache:
    """Closed-loop runs by ``(study, controller, overrides)``, each simulated once.

    ``seed`` pre-fills it with runs made elsewhere on the studies' defaults, e.g. the
    results ``codesign reproduce`` already has (``{study: {controller: run}}``)."""

    def __init__(self, seed: Mapping[str, Mapping[str, ControllerRun]] | None = None) -> None:
        self._runs: dict[tuple[str, str, tuple[str, ...]], ControllerRun] = {}
        self._studies: dict[tuple[str, tuple[str, ...]], Study] = {}
        for study, runs in (seed or {}).items():
            for name, run in runs.items():
                self._runs[(study, name, ())] = run

    def study(self, name: str, overrides: Sequence[str] = ()) -> Study:
        key = (name, tuple(overrides))
        if key not in self._studies:
            self._studies[key] = load_study(name, list(overrides), warn=False)
        return self._studies[key]

    def get(self, study: str, controller: str, overrides: Sequence[str] = ()) -> ControllerRun:
        key = (study, controller, tuple(overrides))
        if key not in self._runs:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")  # case 2 lies outside ΔᵀΔ ≤ I on purpose
                self._runs[key] = run_controller(self.study(study, overrides), controller)
        return self._runs[key]

    def __len__(self) -> int:
        return len(self._runs)


@dataclass(frozen=True)
class Claim:
    id: str
    claim: str
    source: str
    criterion: str
    measure: Callable[[RunCache], dict[str, Any]]
    judge: Callable[[Mapping[str, Any]], tuple[str, str]]
    command: str


@dataclass(frozen=True)
class Entry:
    """One row of the ledger (``claims.json`` holds these, in order)."""

    id: str
    claim: str
    source: str
    criterion: str
    evidence: str
    verdict: str
    command: str
    measured: dict[str, Any]


# ---------------------------------------------------------------- measurements (helpers)


def _settle(v: int | None) -> str:
    return "never" if v is None else f"k = {v}"


def _steps(v: int | None) -> str:
    return "never" if v is None else f"{v} steps"


def _recovery(run: ControllerRun) -> int | None:
    return (run.metrics.get("disturbances") or [{}])[0].get("recovery_steps")


def _y_settling(run: ControllerRun, study: Study) -> int | None:
    """First k after which |y(k)| ≤ tol until the disturbance (the mfac-phi0 definition)."""
    from codesign.metrics import settled_from

    assert study.output is not None
    y = np.abs(run.trajectory.x @ study.output.T).max(axis=1)
    return settled_from(y, 0, DIST_START, study.metrics.tol)


def _imsmc_shape(run: ControllerRun) -> dict[str, Any]:
    max_G, max_L = law_extent(run)
    return {"max_abs_G": max_G, "max_abs_L": max_L, "status": run.metrics["status"]}


def _degenerate(d: Mapping[str, Any]) -> bool:
    """IMSMC used no co-designed surface and no input mapping at any step."""
    return d.get("max_abs_G") == 0.0 and d.get("max_abs_L") == 0.0


def _reason_text(d: Mapping[str, Any], what: str) -> str:
    return (
        f"IMSMC used G(k+1) = 0 and L = 0 at every step (max |G| = {d['max_abs_G']:g}, max |L| = "
        f"{d['max_abs_L']:g}): it is the robust law with G ≡ 0 and Algorithm 1's clipped deadbeat μ0. "
        f"That law, with no learning and no input mapping, gives {what} too."
    )


# ---------------------------------------------------------------- C1: Lemma 1's G


def _measure_lmi(runs: RunCache) -> dict[str, Any]:
    from codesign.errors import DesignError
    from codesign.surface import PAPER_G, certify_surface, design_surface

    model = runs.study(CASE1).plant.nominal()
    scs = design_surface(model, "SCS", "margin")
    other = design_surface(model, "CLARABEL", "margin")
    try:
        paper_ok = certify_surface(model, PAPER_G).max_eig < 0
    except DesignError:
        paper_ok = False
    return {
        "G_scs": scs.G.ravel().tolist(),
        "G_clarabel": other.G.ravel().tolist(),
        "paper_G": PAPER_G.ravel().tolist(),
        "max_deviation": float(np.abs(scs.G - PAPER_G).max()),
        "paper_G_satisfies_lemma1": bool(paper_ok),
    }


def judge_lmi(d: Mapping[str, Any]) -> tuple[str, str]:
    g, c = d["G_scs"], d["G_clarabel"]
    text = (
        f"SCS gives G = [{g[0]:.5f} {g[1]:.5f}], max deviation {d['max_deviation']:.1e} from the paper's "
        f"[{d['paper_G'][0]} {d['paper_G'][1]}]. It is a feasibility LMI: CLARABEL returns another feasible "
        f"G = [{c[0]:.5f} {c[1]:.5f}]; the paper's G satisfies Lemma 1: "
        f"{'yes' if d['paper_G_satisfies_lemma1'] else 'no'}."
    )
    return (HOLDS if d["max_deviation"] <= 5e-5 else FAILS), text


# ---------------------------------------------------------------- "A is faster than B" claims


def _measure_faster(study: str) -> Callable[[RunCache], dict[str, Any]]:
    def measure(runs: RunCache) -> dict[str, Any]:
        ims = runs.get(study, "imsmc")
        warm = runs.get(study, *WARM)
        return {
            "imsmc_settling": ims.metrics["settling_step"],
            "baseline": "robust",
            "baseline_settling": runs.get(study, "robust").metrics["settling_step"],
            "surrogate_settling": runs.get(study, *SURROGATE).metrics["settling_step"],
            "warm_settling": warm.metrics["settling_step"],
            "warm_status": warm.metrics["status"],
            **_imsmc_shape(ims),
        }

    return measure


def judge_faster(d: Mapping[str, Any]) -> tuple[str, str]:
    """IMSMC settles strictly earlier than the baseline; the reason check of the module doc."""
    a, b = d["imsmc_settling"], d["baseline_settling"]
    text = f"Settling: IMSMC {_settle(a)}, {d['baseline']} {_settle(b)}."
    if "warm_settling" in d:
        text += f" (Warm-started IMSMC: {_settle(d['warm_settling'])}, status {d['warm_status']}.)"
    if a is None or (b is not None and a >= b):
        return FAILS, text
    if _degenerate(d) and d["surrogate_settling"] == a:
        return OTHER, f"{text} {_reason_text(d, f'settling at {_settle(a)}')}"
    return HOLDS, text


def _measure_faster_y(runs: RunCache) -> dict[str, Any]:
    study = runs.study(EX2)
    ims = runs.get(EX2, "imsmc")
    return {
        "imsmc_settling": _y_settling(ims, study),
        "baseline": "data-driven SMC (mfac, φ̂(0) = 40)",
        "baseline_settling": _y_settling(runs.get(EX2, "mfac"), study),
        "surrogate_settling": _y_settling(runs.get(EX2, *SURROGATE), study),
        **_imsmc_shape(ims),
    }


# ---------------------------------------------------------------- adaptive baseline


def _measure_adaptive_speed(runs: RunCache) -> dict[str, Any]:
    tuned = runs.get(CASE1, "adaptive", ('adaptive.reading="leakage"', "adaptive.Tp1=0.06"))  # δ0·Tp1 by hand
    return {
        "adaptive_settling": runs.get(CASE1, "adaptive").metrics["settling_step"],
        "robust_settling": runs.get(CASE1, "robust").metrics["settling_step"],
        "adaptive_tuned_settling": tuned.metrics["settling_step"],
        "adaptive_case2_settling": runs.get(CASE2, "adaptive").metrics["settling_step"],
        "robust_case2_settling": runs.get(CASE2, "robust").metrics["settling_step"],
    }


def judge_adaptive_speed(d: Mapping[str, Any]) -> tuple[str, str]:
    a, b = d["adaptive_settling"], d["robust_settling"]
    text = (
        f"Settling, case 1: adaptive {_settle(a)}, robust {_settle(b)} (case 2: adaptive "
        f"{_settle(d['adaptive_case2_settling'])}, robust {_settle(d['robust_case2_settling'])}). "
        f"With a 150× faster proportional adaptation (adaptive.Tp1 = 0.06) the adaptive law settles at "
        f"{_settle(d['adaptive_tuned_settling'])}."
    )
    if a is not None and (b is None or a < b):
        return HOLDS, text
    return FAILS, f"{text} Does not hold {RECONSTRUCTED}."


def _measure_adaptive_recovery(runs: RunCache) -> dict[str, Any]:
    out = {}
    for name in ("adaptive", "robust", "imsmc"):
        run = runs.get(CASE1, name)
        out[f"{name}_recovery"] = _recovery(run)
        out[f"{name}_peak"] = (run.metrics.get("disturbances") or [{}])[0].get("peak")
    return out


def _worse(a: int | None, b: int | None) -> bool:
    """Recovery ``a`` strictly worse than ``b`` ("never" is the worst)."""
    if a is None:
        return b is not None
    return b is not None and a > b


def judge_adaptive_recovery(d: Mapping[str, Any]) -> tuple[str, str]:
    a = d["adaptive_recovery"]
    text = (
        f"Recovery after the burst, case 1: adaptive {_steps(a)}, robust {_steps(d['robust_recovery'])}, "
        f"IMSMC {_steps(d['imsmc_recovery'])}; peak ‖x‖ in the burst: adaptive {d['adaptive_peak']:.3g}, "
        f"robust {d['robust_peak']:.3g}, IMSMC {d['imsmc_peak']:.3g}."
    )
    if _worse(a, d["robust_recovery"]) and _worse(a, d["imsmc_recovery"]):
        return HOLDS, text
    return FAILS, f"{text} Does not hold {RECONSTRUCTED}: the burst hits it harder, but it recovers no slower."


# ---------------------------------------------------------------- chattering, disturbance, Δ = 2


def _measure_chattering(runs: RunCache) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in ("imsmc", "robust", "adaptive"):
        run = runs.get(CASE1, name)
        out[f"{name}_steady"] = steady_chattering(run.trajectory.u)
        out[f"{name}_total"] = run.metrics["chattering"]
    out["surrogate_steady"] = steady_chattering(runs.get(CASE1, *SURROGATE).trajectory.u)
    out.update(_imsmc_shape(runs.get(CASE1, "imsmc")))
    return out


def judge_chattering(d: Mapping[str, Any]) -> tuple[str, str]:
    a = d["imsmc_steady"]
    text = (
        f"Steady TV(u), k = 150…199: IMSMC {a:.3g}, robust {d['robust_steady']:.3g}, adaptive "
        f"{d['adaptive_steady']:.3g} (whole run, transients included: {d['imsmc_total']:.1f}, "
        f"{d['robust_total']:.1f}, {d['adaptive_total']:.1f})."
    )
    if not (a <= d["robust_steady"] and a <= d["adaptive_steady"]):
        if a <= d["robust_steady"]:
            text += f" Smaller than the robust law's, larger than the adaptive law's: does not hold {RECONSTRUCTED}."
        return FAILS, text
    if _degenerate(d) and math.isclose(d["surrogate_steady"], a, rel_tol=1e-6, abs_tol=1e-9):
        return OTHER, f"{text} {_reason_text(d, f'steady TV(u) = {a:.3g}')}"
    return HOLDS, text


def _measure_burst(runs: RunCache) -> dict[str, Any]:
    out = _measure_adaptive_recovery(runs)
    out["surrogate_recovery"] = _recovery(runs.get(CASE1, *SURROGATE))
    out.update(_imsmc_shape(runs.get(CASE1, "imsmc")))
    return out


def judge_burst(d: Mapping[str, Any]) -> tuple[str, str]:
    a = d["imsmc_recovery"]
    text = (
        f"Recovery after the burst, case 1: IMSMC {_steps(a)}, robust {_steps(d['robust_recovery'])}, adaptive "
        f"{_steps(d['adaptive_recovery'])}. Not judged: peak ‖x‖ in the burst, IMSMC {d['imsmc_peak']:.3g}, "
        f"robust {d['robust_peak']:.3g}, adaptive {d['adaptive_peak']:.3g}."
    )
    if not (_worse(d["robust_recovery"], a) and _worse(d["adaptive_recovery"], a)):
        return FAILS, text
    if _degenerate(d) and d["surrogate_recovery"] == a:
        return OTHER, f"{text} {_reason_text(d, f'a recovery in {_steps(a)}')}"
    return HOLDS, text


def _measure_case2(runs: RunCache) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, (ctrl, over) in {"imsmc": ("imsmc", ()), "robust": ("robust", ()), "surrogate": SURROGATE}.items():
        run = runs.get(CASE2, ctrl, over)
        out[f"{key}_settling"] = run.metrics["settling_step"]
        out[f"{key}_recovery"] = _recovery(run)
        out[f"{key}_iae"] = run.metrics["iae"]
    out.update(_imsmc_shape(runs.get(CASE2, "imsmc")))
    return out


def _no_larger(a: float | None, b: float | None) -> bool:
    return a is not None and (b is None or a <= b)


def judge_case2(d: Mapping[str, Any]) -> tuple[str, str]:
    keys = ("settling", "recovery", "iae")
    text = (
        f"Case 2 (Δ = 2): IMSMC settles at {_settle(d['imsmc_settling'])}, recovers in {_steps(d['imsmc_recovery'])}, "
        f"IAE {d['imsmc_iae']:.1f}; robust {_settle(d['robust_settling'])}, {_steps(d['robust_recovery'])}, "
        f"IAE {d['robust_iae']:.1f}. (Over a Δ × x(0) sweep: `codesign ablation`.)"
    )
    if not all(_no_larger(d[f"imsmc_{k}"], d[f"robust_{k}"]) for k in keys):
        return FAILS, text
    same = all(d[f"surrogate_{k}"] == d[f"imsmc_{k}"] for k in keys[:2]) and math.isclose(
        d["surrogate_iae"], d["imsmc_iae"], rel_tol=1e-6
    )
    if _degenerate(d) and same:
        return OTHER, f"{text} {_reason_text(d, 'the same settling, recovery and IAE')}"
    return HOLDS, text


# ---------------------------------------------------------------- Example 2: φ̂(0)


def _measure_phi0(runs: RunCache) -> dict[str, Any]:
    from codesign.commands.mfac_phi0 import sweep

    rows = sweep(EX2, [], [float(v) for v in range(1, 61)])
    div = [r["phi0"] for r in rows if r["diverged"] == "yes"]
    at40 = next(r for r in rows if r["phi0"] == 40.0)
    return {
        "values": [1.0, 60.0, 60],
        "diverged_phi0": div,
        "diverged_below_40": sum(1 for r in rows if r["phi0"] < 40 and r["diverged"] == "yes"),
        "runs_below_40": sum(1 for r in rows if r["phi0"] < 40),
        "diverged_at_40": at40["diverged"] == "yes",
        "final_abs_y_range": [min(r["final_abs_y"] for r in rows), max(r["final_abs_y"] for r in rows)],
    }


def judge_phi0(d: Mapping[str, Any]) -> tuple[str, str]:
    lo, hi = d["final_abs_y_range"]
    text = (
        f"φ̂(0) = 1, 2, …, 60: {len(d['diverged_phi0'])} of 60 runs diverge ({d['diverged_below_40']} of the "
        f"{d['runs_below_40']} below 40); φ̂(0) = 40 diverges: {'yes' if d['diverged_at_40'] else 'no'}; final "
        f"|y| from {lo:.2g} to {hi:.2g}."
    )
    if d["diverged_below_40"] == d["runs_below_40"] and not d["diverged_at_40"]:
        return HOLDS, text
    return FAILS, f"{text} Does not hold {RECONSTRUCTED} (`codesign mfac-phi0`)."


# ---------------------------------------------------------------- Theorem 1 (1): the band


def _segments_in_band(sn: np.ndarray, omega: float, start: int, end: int) -> tuple[int | None, int]:
    """``(first k in [start, end) with ‖s‖ ≤ Ω, exits after it)``: an exit is a step back out."""
    seg = sn[start:end] <= omega
    hit = np.nonzero(seg)[0]
    if hit.size == 0:
        return None, 0
    k0 = int(hit[0])
    return start + k0, int(np.count_nonzero(~seg[k0:]))


def _measure_band(runs: RunCache) -> dict[str, Any]:
    from codesign.metrics import settled_from
    from codesign.theory import omega_bound

    out: dict[str, Any] = {}
    for case in (CASE1, CASE2):
        run = runs.get(case, "imsmc")
        omega = float(run.params["Omega"])
        xiT = float(run.params["xiT"])
        nu = run.trajectory.s.shape[1]
        sn = np.linalg.norm(run.trajectory.s, axis=1)
        K = sn.size
        k_r, exits_a = _segments_in_band(sn, omega, 0, DIST_START)
        k_e, exits_b = _segments_in_band(sn, omega, DIST_STOP + 1, K)
        stays_a, stays_b = settled_from(sn, 0, DIST_START, omega), settled_from(sn, DIST_STOP + 1, K, omega)
        varpi = np.column_stack([np.asarray(run.trajectory.extra[f"varpi{i + 1}"], dtype=float) for i in range(nu)])
        mu0 = np.asarray(run.trajectory.extra["mu0"], dtype=float)
        # steps k whose increment ϖ1(k) − ϖ1(k−1) (= varpi[k+1] − varpi[k]) lies inside a band segment
        ks = [k for lo, hi in ((k_r, DIST_START - 1), (k_e, K - 1)) if lo is not None for k in range(lo, hi)]
        dvarpi = float(np.linalg.norm(varpi[[k + 1 for k in ks]] - varpi[ks], axis=1).max()) if ks else math.nan
        bound = math.nan
        if ks and dvarpi < math.sqrt(nu) * xiT:
            bound = omega_bound(dvarpi, xiT, mu0[ks], nu)
        sup_s = float(sn[ks].max()) if ks else math.nan
        out[case] = {
            "Omega": omega,
            "xiT": xiT,
            "reaching_step": k_r,
            "exits_before_burst": exits_a,
            "stays_from": stays_a,
            "reentry_step": k_e,
            "stays_from_after_burst": stays_b,
            "exits_after_burst": exits_b,
            "delta_bar_measured": dvarpi,
            "sqrt_nu_xiT": math.sqrt(nu) * xiT,
            "omega_theorem": bound,
            "sup_s_in_band": sup_s,
        }
    return out


def judge_band(d: Mapping[str, Any]) -> tuple[str, str]:
    parts, stays, applies, within = [], True, True, True
    for case, c in d.items():
        ok = c["reaching_step"] is not None and c["exits_before_burst"] == 0
        ok = ok and c["reentry_step"] is not None and c["exits_after_burst"] == 0
        stays &= ok
        hyp = c["delta_bar_measured"] < c["sqrt_nu_xiT"]
        applies &= hyp
        if hyp:
            within &= c["sup_s_in_band"] <= c["omega_theorem"]
        parts.append(
            f"{case}: enters ‖s‖ ≤ {c['Omega']:g} at {_settle(c['reaching_step'])}, leaves it "
            f"{c['exits_before_burst']} times before the burst (in it for good from {_settle(c['stays_from'])}); "
            f"re-enters at {_settle(c['reentry_step'])}, leaves {c['exits_after_burst']} times after it (for good "
            f"from {_settle(c['stays_from_after_burst'])}); measured δ̄ = max ‖ϖ1(k) − ϖ1(k−1)‖ in the band = "
            f"{c['delta_bar_measured']:.3g} (hypothesis needs < √nu ξT = {c['sqrt_nu_xiT']:g}); sup ‖s‖ there "
            f"{c['sup_s_in_band']:.3g}" + (f", Theorem 1's Ω(δ̄) = {c['omega_theorem']:.3g}" if hyp else "") + "."
        )
    text = " ".join(parts)
    if not stays and not applies:
        return FAILS, (
            f"{text} The example does not meet the theorem's hypothesis either (δ̄ ≥ √nu ξT): what fails is the "
            "claim on the example, not the theorem's logic."
        )
    if not stays or not within:
        return FAILS, text
    if not applies:
        return OTHER, f"{text} The band holds although the theorem's hypothesis δ̄ < √nu ξT does not."
    return HOLDS, text


# ---------------------------------------------------------------- Theorem 1 (2): stability of A_g

MAX_CERTIFY = 40  # distinct surfaces certified by the LMI per claim (each is one small SDP)


def _surfaces_used(run: ControllerRun) -> np.ndarray:
    """The distinct G(k+1) (rows, vec column-major) the law used."""
    extra = run.trajectory.extra
    cols = sorted((c for c in extra if c[0] == "G" and c[1:].isdigit()), key=lambda c: int(c[1:]))
    G = np.column_stack([np.asarray(extra[c], dtype=float) for c in cols])
    G = G[np.isfinite(G).all(axis=1)]
    return np.unique(G, axis=0)


def _measure_stability(overrides: Sequence[str]) -> Callable[[RunCache], dict[str, Any]]:
    def measure(runs: RunCache) -> dict[str, Any]:
        from codesign.surface import certify_surface, sliding_dynamics

        out: dict[str, Any] = {}
        for case in (CASE1, CASE2):
            run = runs.get(case, "imsmc", overrides)
            model = runs.study(case).plant.nominal()
            nu, n1 = model.nu, model.nx - model.nu
            Gs = _surfaces_used(run)
            rho = [
                float(np.abs(np.linalg.eigvals(sliding_dynamics(model, g.reshape(nu, n1, order="F")))).max())
                for g in Gs
            ]
            pick = Gs if len(Gs) <= MAX_CERTIFY else Gs[np.linspace(0, len(Gs) - 1, MAX_CERTIFY).astype(int)]
            cert = 0
            for g in pick:
                try:
                    certify_surface(model, g.reshape(nu, n1, order="F"))
                    cert += 1
                except Exception:  # DesignError or a solver error: not certified either way
                    pass
            out[case] = {
                "distinct_G": len(Gs),
                "all_zero": bool(len(Gs) == 1 and not Gs.any()),
                "nominal_stable": int(sum(r < 1 for r in rho)),
                "max_rho": max(rho) if rho else math.nan,
                "certified": cert,
                "certify_checked": len(pick),
                "max_abs_G": float(np.abs(Gs).max()),
                "status": run.metrics["status"],
            }
        return out

    return measure


def judge_stability(d: Mapping[str, Any]) -> tuple[str, str]:
    parts, ok, trivial = [], True, True
    for case, c in d.items():
        ok &= c["nominal_stable"] == c["distinct_G"] and c["certified"] == c["certify_checked"]
        trivial &= c["all_zero"]
        parts.append(
            f"{case}: {c['distinct_G']} distinct G(k+1) (max |G| {c['max_abs_G']:.3g}), nominal A_g Schur stable for "
            f"{c['nominal_stable']} (max spectral radius {c['max_rho']:.3g}), Lemma 1 certified for "
            f"{c['certified']} of {c['certify_checked']} checked; run {c['status']}."
        )
    text = " ".join(parts)
    if not ok:
        return FAILS, text
    if trivial:
        return OTHER, (
            f"{text} The only surface is G ≡ 0, so A_g = A11: the open-loop block, stable on its own "
            "(and robustly, by Lemma 1 with G = 0). Nothing co-designed is being certified."
        )
    return HOLDS, text


# ---------------------------------------------------------------- the Remark: where the speed-up comes from


def _measure_source(runs: RunCache) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for i, case in enumerate((CASE1, CASE2), start=1):
        out[f"case{i}"] = {
            "imsmc": runs.get(case, "imsmc").metrics["settling_step"],
            "robust": runs.get(case, "robust").metrics["settling_step"],
            "robust_mu0_G0": runs.get(case, *SURROGATE).metrics["settling_step"],
            "robust_mu0": runs.get(case, *MU0_RULE).metrics["settling_step"],
            **_imsmc_shape(runs.get(case, "imsmc")),
        }
    return out


def judge_source(d: Mapping[str, Any]) -> tuple[str, str]:
    text = " ".join(
        f"{case}: IMSMC {_settle(c['imsmc'])}, robust {_settle(c['robust'])}, "
        f"robust + μ0 rule {_settle(c['robust_mu0'])}, "
        f"robust + μ0 rule + G ≡ 0 {_settle(c['robust_mu0_G0'])}; IMSMC's max |G(k+1)| = {c['max_abs_G']:g}."
        for case, c in d.items()
    )
    faster = all(c["imsmc"] is not None and _worse(c["robust"], c["imsmc"]) for c in d.values())
    explained = all(_degenerate(c) and c["robust_mu0_G0"] == c["imsmc"] for c in d.values())
    if faster and not explained:
        return HOLDS, text
    return FAILS, (
        f"{text} The surface is never adjusted (G(k+1) ≡ 0); the μ0 rule and the surface s = x2 reproduce the "
        "speed-up without any co-design (`codesign ablation`)."
        if explained
        else text
    )


# ---------------------------------------------------------------- model knowledge


def _measure_model_use(runs: RunCache) -> dict[str, Any]:
    """u(0) of IMSMC built on the nominal A and on a 10 % perturbed A, same state."""
    from dataclasses import replace

    from codesign.controllers.base import make_controller

    study = runs.study(CASE1)
    model = study.plant.nominal()
    us = []
    for A in (model.A, 1.1 * model.A):
        ctrl = make_controller("imsmc", study.controller_params.get("imsmc"), replace(model, A=A))
        us.append(float(ctrl.step(0, study.x0.copy()).u[0]))
    return {"u0_nominal": us[0], "u0_perturbed_A": us[1], **_imsmc_shape(runs.get(CASE1, "imsmc"))}


def judge_model_use(d: Mapping[str, Any]) -> tuple[str, str]:
    uses_model = d["u0_nominal"] != d["u0_perturbed_A"]
    text = (
        f"u(0) with the nominal A: {d['u0_nominal']:.6g}; with 1.1·A: {d['u0_perturbed_A']:.6g}. "
        f"max |L| over the run: {d['max_abs_L']:g}."
    )
    if not uses_model:
        return HOLDS, f"{text} The law does not depend on the model."
    return OTHER, (
        f"{text} IMSMC identifies nothing because it is given the nominal model (A, B in UBS-15/UBS-20, "
        "D, E in Lemma 1); its prediction is model-based, and with L ≡ 0 the historical data add nothing. "
        "The data-driven SMC is given only y."
    )


# ---------------------------------------------------------------- not testable


def _measure_nothing(runs: RunCache) -> dict[str, Any]:
    return {}


def judge_tuning(d: Mapping[str, Any]) -> tuple[str, str]:
    return UNTESTABLE, (
        "A statement about how the baseline's parameters were found (by trial and error) and about "
        "'application efficiency'; no closed-loop measurement can confirm or refute it. Related, and "
        "measured: with the printed values the adaptive law is not faster (C4)."
    )


# ---------------------------------------------------------------- the ledger

_C = "codesign claims --only {}"
_SETTLE = "settling step = first k after which ‖x(k)‖ ≤ 0.05 until the disturbance at k = 50 (metrics.tol)"
_REASON = (
    " Reason check: if the G(k+1) and L the IMSMC law used are all 0 and the robust law with Algorithm 1's μ0 "
    "rule and G ≡ 0 (no learning) gives the same number, the verdict is holds-for-another-reason."
)
_IMSMC = "IMSMC = `imsmc` defaults (formulation paper, gauss-newton, zero start as the paper's remark, N = 2, Ω = 0.05)"

CLAIMS: tuple[Claim, ...] = (
    Claim(
        "C1",
        "Solving LMI (UBS-8) gives G = [0.0728 0.4562].",
        "Sec. IV, Example 1; Lemma 1",
        "Lemma 1's LMI solved with SCS (normalisation `margin`) gives G within 5e-5 of the paper's value in every "
        "entry (agreement to its 4 decimals).",
        _measure_lmi,
        judge_lmi,
        _C.format("C1") + "; codesign design-g --solver SCS",
    ),
    Claim(
        "C2",
        "IMSMC converges faster than the robust SMC law (Δ = 0.8).",
        "Sec. IV, Example 1, case 1, Fig. 1",
        f"{_IMSMC}; {_SETTLE}; holds if IMSMC's settling step is smaller than the robust law's (Lemma 1 G, "
        f"μ0 = 0.1).{_REASON}",
        _measure_faster(CASE1),
        judge_faster,
        _C.format("C2") + "; codesign run example1-case1 --controllers robust,imsmc",
    ),
    Claim(
        "C3",
        "IMSMC converges faster than the robust SMC law (Δ = 2, beyond ΔᵀΔ ≤ I).",
        "Sec. IV, Example 1, case 2, Fig. 2",
        f"As C2, on case 2 (Δ = 2).{_REASON}",
        _measure_faster(CASE2),
        judge_faster,
        _C.format("C3") + "; codesign run example1-case2 --controllers robust,imsmc",
    ),
    Claim(
        "C4",
        "The adaptive SMC law converges faster than the robust law.",
        "Sec. IV, Example 1, case 1, Fig. 1",
        f"{_SETTLE}; holds if the adaptive law (paper's parameter values, our reconstruction) settles before the "
        "robust law.",
        _measure_adaptive_speed,
        judge_adaptive_speed,
        _C.format("C4") + "; codesign run example1-case1 --controllers robust,adaptive",
    ),
    Claim(
        "C5",
        "Under the adaptive law the state hardly returns to equilibrium once disturbed.",
        "Sec. IV, Example 1, case 1",
        "Recovery steps (steps after the burst ends at k = 95 until ‖x‖ ≤ 0.05 for good; never = worst): holds if the "
        "adaptive law's are larger than both the robust law's and IMSMC's.",
        _measure_adaptive_recovery,
        judge_adaptive_recovery,
        _C.format("C5") + "; codesign run example1-case1 --controllers robust,imsmc,adaptive",
    ),
    Claim(
        "C6",
        "IMSMC keeps the chattering small.",
        "Sec. IV, Example 1, case 1, Fig. 1(d)",
        "Chattering = total variation Σ|u(k) − u(k−1)| over the last 50 steps (k = 150…199: quasi-sliding regime, "
        "after every law has recovered from the burst); holds if IMSMC's is no larger than the robust and the "
        f"adaptive law's. Whole-run TV is reported, not judged (it is dominated by the reaching transient).{_REASON}",
        _measure_chattering,
        judge_chattering,
        _C.format("C6") + "; codesign run example1-case1 --controllers robust,imsmc,adaptive",
    ),
    Claim(
        "C7",
        "IMSMC overcomes the burst disturbance better.",
        "Sec. IV, Example 1, case 1, Fig. 1",
        "Recovery steps after the burst (as C5): holds if IMSMC's are smaller than both the robust and the adaptive "
        f"law's. The peak ‖x‖ during the burst is reported, not judged.{_REASON}",
        _measure_burst,
        judge_burst,
        _C.format("C7") + "; codesign run example1-case1 --controllers robust,imsmc,adaptive",
    ),
    Claim(
        "C8",
        "IMSMC is more robust at Δ = 2.",
        "Sec. IV, Example 1, case 2, Fig. 2",
        "Case 2: holds if IMSMC settles before and recovers after the burst, and its settling step, recovery steps "
        f"and IAE (Σ‖x(k)‖) are each no larger than the robust law's.{_REASON}",
        _measure_case2,
        judge_case2,
        _C.format("C8") + "; codesign ablation",
    ),
    Claim(
        "C9",
        "The data-driven SMC's output diverges unless φ̂(0) = 40.",
        "Sec. IV, Example 2",
        "mfac (paper's parameters, our reconstruction) on Example 2 for φ̂(0) = 1, 2, …, 60: holds if every run with "
        "φ̂(0) < 40 diverges (simulator bound, non-finite state, or final |y| > 10·max(|y(0)|, 1)) and φ̂(0) = 40 "
        "does not.",
        _measure_phi0,
        judge_phi0,
        _C.format("C9") + "; codesign mfac-phi0 --phi0 1:60:60",
    ),
    Claim(
        "C10",
        "IMSMC makes the output converge faster than the data-driven SMC.",
        "Sec. IV, Example 2, Fig. 3",
        "Settling step of |y(k)| (first k after which |y| ≤ 0.05 until k = 50): holds if IMSMC's is smaller than "
        f"mfac's (φ̂(0) = 40).{_REASON}",
        _measure_faster_y,
        judge_faster,
        _C.format("C10") + "; codesign run example2 --controllers imsmc,mfac",
    ),
    Claim(
        "C11",
        "Theorem 1 (1): the trajectories are driven into the band ‖s‖ ≤ Ω and stay there.",
        "Sec. III, Theorem 1 (1), UBS-25",
        "IMSMC, both Example 1 cases, Ω = imsmc.Omega = 0.05: ‖s‖ enters the band before k = 50 and never leaves "
        "it until k = 50, and re-enters after the burst (k > 95) and never leaves it until the end. The burst "
        "breaks the hypothesis ‖ϖ1(k) − ϖ1(k−1)‖ < δ̄ and is excluded. Hypothesis check: δ̄ measured on the band "
        "steps; if δ̄ < √nu ξT, sup ‖s‖ there must also be ≤ Theorem 1's Ω(δ̄) (codesign.theory.omega_bound), "
        "and if δ̄ ≥ √nu ξT a band that holds holds-for-another-reason.",
        _measure_band,
        judge_band,
        _C.format("C11") + "; codesign run example1-case1 --controllers imsmc",
    ),
    Claim(
        "C12",
        "Theorem 1 (2): the sliding dynamics are stable for the solved G(k+1).",
        "Sec. III, Theorem 1 (2), UBS-18-1",
        f"{_IMSMC}, both Example 1 cases: every distinct G(k+1) the law used gives a Schur-stable nominal "
        "A_g = A11 − A12 G and satisfies Lemma 1 (certify_surface; at most 40 distinct G certified per run). "
        "Holds if all do; holds-for-another-reason if the only G is 0 (A_g = A11, nothing co-designed).",
        _measure_stability(()),
        judge_stability,
        _C.format("C12"),
    ),
    Claim(
        "C13",
        "Theorem 1 (2) for any solution of UBS-21 (here: a warm-started solver).",
        "Sec. III, Theorem 1 (2) and its proof",
        "As C12, with imsmc.init = warm (the same UBS-21, solved from the previous step's solution). The proof's "
        "R̂1 = X1 L Lᵀ X1ᵀ has rank ≤ 1 < n1 = 2, so it is not the positive-definite R1 Lemma 1 needs: the theorem "
        "gives no guarantee to fall back on, and the measurement decides.",
        _measure_stability(WARM[1]),
        judge_stability,
        _C.format("C13") + "; codesign settling",
    ),
    Claim(
        "C14",
        "The co-design accelerates convergence because the sliding surface is adjusted online.",
        "Sec. III, Remark after Box I",
        "Holds if IMSMC settles earlier than the robust law in both cases and the robust law with Algorithm 1's μ0 "
        "rule and a fixed G ≡ 0 (no surface adjustment, no input mapping) does not reproduce IMSMC's settling "
        "steps; does-not-hold if it does while IMSMC's G(k+1) ≡ 0.",
        _measure_source,
        judge_source,
        _C.format("C14") + "; codesign ablation",
    ),
    Claim(
        "C15",
        "IMSMC needs no identification of model parameters; it predicts the future from historical data.",
        "Sec. IV, Example 2 (conclusion)",
        "Build IMSMC on the nominal A and on 1.1·A and apply one step to the same x(0): if u(0) differs the law uses "
        "the model, and 'no identification' holds only because the model is given (holds-for-another-reason); "
        "if it does not differ the claim holds.",
        _measure_model_use,
        judge_model_use,
        _C.format("C15"),
    ),
    Claim(
        "C16",
        "The adaptive law's parameters need trial-and-error tuning, which reduces its efficiency.",
        "Sec. IV, Example 1, case 1",
        "None possible: a statement about the design process.",
        _measure_nothing,
        judge_tuning,
        _C.format("C16"),
    ),
)


def claim_ids() -> list[str]:
    return [c.id for c in CLAIMS]


def evaluate(
    only: Sequence[str] | None = None,
    runs: RunCache | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Entry]:
    """Measure and judge the claims (all, or the ids in ``only``, in ledger order)."""
    from codesign.errors import ConfigError

    wanted = set(only or claim_ids())
    unknown = wanted - set(claim_ids())
    if unknown:
        raise ConfigError(
            "--only", f"unknown claim id(s) {', '.join(sorted(unknown))} (known: {', '.join(claim_ids())})"
        )
    runs = runs if runs is not None else RunCache()
    out = []
    for c in CLAIMS:
        if c.id not in wanted:
            continue
        if progress:
            progress(f"[claims] {c.id}: {c.claim}")
        measured = c.measure(runs)
        verdict, evidence = c.judge(measured)
        assert verdict in VERDICTS, verdict
        out.append(Entry(c.id, c.claim, c.source, c.criterion, evidence, verdict, c.command, _jsonable(measured)))
    return out


def _jsonable(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def ledger_json(entries: Sequence[Entry]) -> str:
    return json.dumps([asdict(e) for e in entries], indent=2, ensure_ascii=False) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def ledger_markdown(entries: Sequence[Entry]) -> str:
    counts = {v: sum(e.verdict == v for e in entries) for v in VERDICTS}
    lines = [
        "# Claims ledger",
        "",
        "Each claim of the paper, the criterion fixed before measuring (below the table), what was measured and "
        "the verdict. Re-check one claim with the command in its row.",
        "",
        "Verdicts: " + ", ".join(f"{v} {n}" for v, n in counts.items()) + ".",
        "",
        "| id | claim | source | verdict | evidence | command |",
        "|---|---|---|---|---|---|",
    ]
    for e in entries:
        cmd = "; ".join(f"`{c.strip()}`" for c in e.command.split(";"))
        lines.append(
            f"| {e.id} | {_cell(e.claim)} | {_cell(e.source)} | **{e.verdict}** | {_cell(e.evidence)} | {_cell(cmd)} |"
        )
    lines += ["", "## Criteria", ""]
    lines += [f"- **{e.id}**: {e.criterion}" for e in entries]
    return "\n".join(lines) + "\n"


def write_ledger(folder: Path, entries: Sequence[Entry]) -> None:
    """``claims.md`` and ``claims.json`` into an existing folder."""
    from codesign.results import write_text_atomic

    write_text_atomic(Path(folder) / "claims.md", ledger_markdown(entries))
    write_text_atomic(Path(folder) / "claims.json", ledger_json(entries))


def reproduce_extra(
    folder: Path, studies: Mapping[str, Study], results: Mapping[str, Mapping[str, ControllerRun]]
) -> None:
    """The ``extra`` hook of :func:`codesign.reproduce.reproduce`: the ledger, reusing its runs."""
    write_ledger(folder, evaluate(runs=RunCache(results)))
