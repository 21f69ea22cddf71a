"""Claims of Section IV, Example 1 (C1–C8, C16): Lemma 1's G, IMSMC against the robust and the
adaptive laws on both cases (settling, recovery, chattering, Δ = 2)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from codesign.paper.ablation import steady_chattering
from codesign.paper.claims.common import (
    CASE1,
    CASE2,
    CMD,
    FAILS,
    HOLDS,
    IMSMC_TEXT,
    REASON_TEXT,
    RECONSTRUCTED,
    SETTLE_TEXT,
    SURROGATE,
    UNTESTABLE,
    WARM,
    fmt_settle,
    fmt_steps,
    imsmc_shape,
    reason_checked,
    recovery_of,
    worse,
)
from codesign.paper.claims.ledger import RunCache, register_claim

__all__ = [
    "judge_lmi", "judge_faster", "judge_adaptive_speed", "judge_adaptive_recovery", "judge_chattering",
    "judge_burst", "judge_case2", "judge_tuning",
]


def judge_lmi(d: Mapping[str, Any]) -> tuple[str, str]:
    """C1: Lemma 1's G from SCS agrees with the paper's to 5e-5.

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    g, c = d["G_scs"], d["G_clarabel"]
    text = (
        f"SCS gives G = [{g[0]:.5f} {g[1]:.5f}], max deviation {d['max_deviation']:.1e} from the paper's "
        f"[{d['paper_G'][0]} {d['paper_G'][1]}]. It is a feasibility LMI: CLARABEL returns another feasible "
        f"G = [{c[0]:.5f} {c[1]:.5f}]; the paper's G satisfies Lemma 1: "
        f"{'yes' if d['paper_G_satisfies_lemma1'] else 'no'}."
    )
    return (HOLDS if d["max_deviation"] <= 5e-5 else FAILS), text


@register_claim(
    "C1",
    "Solving LMI (UBS-8) gives G = [0.0728 0.4562].",
    "Sec. IV, Example 1; Lemma 1",
    "Lemma 1's LMI solved with SCS (normalisation `margin`) gives G within 5e-5 of the paper's value in every "
        "entry (agreement to its 4 decimals).",
    CMD.format("C1") + "; codesign design-g --solver SCS",
    judge=judge_lmi,
)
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
            **imsmc_shape(ims),
        }

    return measure


def judge_faster(d: Mapping[str, Any]) -> tuple[str, str]:
    """IMSMC settles strictly earlier than the baseline; the reason check of the module doc.

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    a, b = d["imsmc_settling"], d["baseline_settling"]
    text = f"Settling: IMSMC {fmt_settle(a)}, {d['baseline']} {fmt_settle(b)}."
    if "warm_settling" in d:
        text += f" (Warm-started IMSMC: {fmt_settle(d['warm_settling'])}, status {d['warm_status']}.)"
    met = a is not None and (b is None or a < b)
    return reason_checked(d, text, met, d["surrogate_settling"] == a, f"settling at {fmt_settle(a)}")


@register_claim(
    "C2",
    "IMSMC converges faster than the robust SMC law (Δ = 0.8).",
    "Sec. IV, Example 1, case 1, Fig. 1",
    f"{IMSMC_TEXT}; {SETTLE_TEXT}; holds if IMSMC's settling step is smaller than the robust law's (Lemma 1 G, "
        f"μ0 = 0.1).{REASON_TEXT}",
    CMD.format("C2") + "; codesign run example1-case1 --controllers robust,imsmc",
    judge=judge_faster,
)
def _measure_c2(runs: RunCache) -> dict[str, Any]:
    return _measure_faster(CASE1)(runs)


@register_claim(
    "C3",
    "IMSMC converges faster than the robust SMC law (Δ = 2, beyond ΔᵀΔ ≤ I).",
    "Sec. IV, Example 1, case 2, Fig. 2",
    f"As C2, on case 2 (Δ = 2).{REASON_TEXT}",
    CMD.format("C3") + "; codesign run example1-case2 --controllers robust,imsmc",
    judge=judge_faster,
)
def _measure_c3(runs: RunCache) -> dict[str, Any]:
    return _measure_faster(CASE2)(runs)


def judge_adaptive_speed(d: Mapping[str, Any]) -> tuple[str, str]:
    """C4: the adaptive law settles before the robust law.

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    a, b = d["adaptive_settling"], d["robust_settling"]
    text = (
        f"Settling, case 1: adaptive {fmt_settle(a)}, robust {fmt_settle(b)} (case 2: adaptive "
        f"{fmt_settle(d['adaptive_case2_settling'])}, robust {fmt_settle(d['robust_case2_settling'])}). "
        f"With a 150× faster proportional adaptation (adaptive.Tp1 = 0.06) the adaptive law settles at "
        f"{fmt_settle(d['adaptive_tuned_settling'])}."
    )
    if a is not None and (b is None or a < b):
        return HOLDS, text
    return FAILS, f"{text} Does not hold {RECONSTRUCTED}."


@register_claim(
    "C4",
    "The adaptive SMC law converges faster than the robust law.",
    "Sec. IV, Example 1, case 1, Fig. 1",
    f"{SETTLE_TEXT}; holds if the adaptive law (paper's parameter values, our reconstruction) settles before the "
        "robust law.",
    CMD.format("C4") + "; codesign run example1-case1 --controllers robust,adaptive",
    judge=judge_adaptive_speed,
)
def _measure_adaptive_speed(runs: RunCache) -> dict[str, Any]:
    tuned = runs.get(CASE1, "adaptive", ('adaptive.reading="leakage"', "adaptive.Tp1=0.06"))  # δ0·Tp1 by hand
    return {
        "adaptive_settling": runs.get(CASE1, "adaptive").metrics["settling_step"],
        "robust_settling": runs.get(CASE1, "robust").metrics["settling_step"],
        "adaptive_tuned_settling": tuned.metrics["settling_step"],
        "adaptive_case2_settling": runs.get(CASE2, "adaptive").metrics["settling_step"],
        "robust_case2_settling": runs.get(CASE2, "robust").metrics["settling_step"],
    }


def judge_adaptive_recovery(d: Mapping[str, Any]) -> tuple[str, str]:
    """C5: the adaptive law recovers from the burst slower than the robust law and IMSMC.

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    a = d["adaptive_recovery"]
    text = (
        f"Recovery after the burst, case 1: adaptive {fmt_steps(a)}, robust {fmt_steps(d['robust_recovery'])}, "
        f"IMSMC {fmt_steps(d['imsmc_recovery'])}; peak ‖x‖ in the burst: adaptive {d['adaptive_peak']:.3g}, "
        f"robust {d['robust_peak']:.3g}, IMSMC {d['imsmc_peak']:.3g}."
    )
    if worse(a, d["robust_recovery"]) and worse(a, d["imsmc_recovery"]):
        return HOLDS, text
    return FAILS, f"{text} Does not hold {RECONSTRUCTED}: the burst hits it harder, but it recovers no slower."


@register_claim(
    "C5",
    "Under the adaptive law the state hardly returns to equilibrium once disturbed.",
    "Sec. IV, Example 1, case 1",
    "Recovery steps (steps after the burst ends at k = 95 until ‖x‖ ≤ 0.05 for good; never = worst): holds if the "
        "adaptive law's are larger than both the robust law's and IMSMC's.",
    CMD.format("C5") + "; codesign run example1-case1 --controllers robust,imsmc,adaptive",
    judge=judge_adaptive_recovery,
)
def _measure_adaptive_recovery(runs: RunCache) -> dict[str, Any]:
    out = {}
    for name in ("adaptive", "robust", "imsmc"):
        run = runs.get(CASE1, name)
        out[f"{name}_recovery"] = recovery_of(run)
        out[f"{name}_peak"] = (run.metrics.get("disturbances") or [{}])[0].get("peak")
    return out


def judge_chattering(d: Mapping[str, Any]) -> tuple[str, str]:
    """C6: IMSMC's steady TV(u) is no larger than the robust and adaptive laws'; the reason check.

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    a = d["imsmc_steady"]
    text = (
        f"Steady TV(u), k = 150…199: IMSMC {a:.3g}, robust {d['robust_steady']:.3g}, adaptive "
        f"{d['adaptive_steady']:.3g} (whole run, transients included: {d['imsmc_total']:.1f}, "
        f"{d['robust_total']:.1f}, {d['adaptive_total']:.1f})."
    )
    met = a <= d["robust_steady"] and a <= d["adaptive_steady"]
    if not met and a <= d["robust_steady"]:
        text += f" Smaller than the robust law's, larger than the adaptive law's: does not hold {RECONSTRUCTED}."
    same = math.isclose(d["surrogate_steady"], a, rel_tol=1e-6, abs_tol=1e-9)
    return reason_checked(d, text, met, same, f"steady TV(u) = {a:.3g}")


@register_claim(
    "C6",
    "IMSMC keeps the chattering small.",
    "Sec. IV, Example 1, case 1, Fig. 1(d)",
    "Chattering = total variation Σ|u(k) − u(k−1)| over the last 50 steps (k = 150…199: quasi-sliding regime, "
        "after every law has recovered from the burst); holds if IMSMC's is no larger than the robust and the "
        "adaptive law's. Whole-run TV is reported, not judged (it is dominated by the reaching transient)."
        + REASON_TEXT,
    CMD.format("C6") + "; codesign run example1-case1 --controllers robust,imsmc,adaptive",
    judge=judge_chattering,
)
def _measure_chattering(runs: RunCache) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in ("imsmc", "robust", "adaptive"):
        run = runs.get(CASE1, name)
        out[f"{name}_steady"] = steady_chattering(run.trajectory.u)
        out[f"{name}_total"] = run.metrics["chattering"]
    out["surrogate_steady"] = steady_chattering(runs.get(CASE1, *SURROGATE).trajectory.u)
    out.update(imsmc_shape(runs.get(CASE1, "imsmc")))
    return out


def judge_burst(d: Mapping[str, Any]) -> tuple[str, str]:
    """C7: IMSMC recovers from the burst sooner than both baselines; the reason check.

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    a = d["imsmc_recovery"]
    text = (
        f"Recovery after the burst, case 1: IMSMC {fmt_steps(a)}, robust {fmt_steps(d['robust_recovery'])}, adaptive "
        f"{fmt_steps(d['adaptive_recovery'])}. Not judged: peak ‖x‖ in the burst, IMSMC {d['imsmc_peak']:.3g}, "
        f"robust {d['robust_peak']:.3g}, adaptive {d['adaptive_peak']:.3g}."
    )
    met = worse(d["robust_recovery"], a) and worse(d["adaptive_recovery"], a)
    return reason_checked(d, text, met, d["surrogate_recovery"] == a, f"a recovery in {fmt_steps(a)}")


@register_claim(
    "C7",
    "IMSMC overcomes the burst disturbance better.",
    "Sec. IV, Example 1, case 1, Fig. 1",
    "Recovery steps after the burst (as C5): holds if IMSMC's are smaller than both the robust and the adaptive "
        f"law's. The peak ‖x‖ during the burst is reported, not judged.{REASON_TEXT}",
    CMD.format("C7") + "; codesign run example1-case1 --controllers robust,imsmc,adaptive",
    judge=judge_burst,
)
def _measure_burst(runs: RunCache) -> dict[str, Any]:
    out = _measure_adaptive_recovery(runs)
    out["surrogate_recovery"] = recovery_of(runs.get(CASE1, *SURROGATE))
    out.update(imsmc_shape(runs.get(CASE1, "imsmc")))
    return out


def _no_larger(a: float | None, b: float | None) -> bool:
    return a is not None and (b is None or a <= b)


def judge_case2(d: Mapping[str, Any]) -> tuple[str, str]:
    """C8: at Δ = 2, IMSMC's settling, recovery and IAE are no larger than the robust law's; the reason check.

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    keys = ("settling", "recovery", "iae")
    text = (
        f"Case 2 (Δ = 2): IMSMC settles at {fmt_settle(d['imsmc_settling'])}, recovers in "
        f"{fmt_steps(d['imsmc_recovery'])}, IAE {d['imsmc_iae']:.1f}; robust {fmt_settle(d['robust_settling'])}, "
        f"{fmt_steps(d['robust_recovery'])}, IAE {d['robust_iae']:.1f}. (Over a Δ × x(0) sweep: `codesign ablation`.)"
    )
    met = all(_no_larger(d[f"imsmc_{k}"], d[f"robust_{k}"]) for k in keys)
    same = all(d[f"surrogate_{k}"] == d[f"imsmc_{k}"] for k in keys[:2]) and math.isclose(
        d["surrogate_iae"], d["imsmc_iae"], rel_tol=1e-6
    )
    return reason_checked(d, text, met, same, "the same settling, recovery and IAE")


@register_claim(
    "C8",
    "IMSMC is more robust at Δ = 2.",
    "Sec. IV, Example 1, case 2, Fig. 2",
    "Case 2: holds if IMSMC settles before and recovers after the burst, and its settling step, recovery steps "
        f"and IAE (Σ‖x(k)‖) are each no larger than the robust law's.{REASON_TEXT}",
    CMD.format("C8") + "; codesign ablation",
    judge=judge_case2,
)
def _measure_case2(runs: RunCache) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, (ctrl, over) in {"imsmc": ("imsmc", ()), "robust": ("robust", ()), "surrogate": SURROGATE}.items():
        run = runs.get(CASE2, ctrl, over)
        out[f"{key}_settling"] = run.metrics["settling_step"]
        out[f"{key}_recovery"] = recovery_of(run)
        out[f"{key}_iae"] = run.metrics["iae"]
    out.update(imsmc_shape(runs.get(CASE2, "imsmc")))
    return out


def judge_tuning(d: Mapping[str, Any]) -> tuple[str, str]:
    """C16: not testable (a statement about the design process).

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    return UNTESTABLE, (
        "A statement about how the baseline's parameters were found (by trial and error) and about "
        "'application efficiency'; no closed-loop measurement can confirm or refute it. Related, and "
        "measured: with the printed values the adaptive law is not faster (C4)."
    )


@register_claim(
    "C16",
    "The adaptive law's parameters need trial-and-error tuning, which reduces its efficiency.",
    "Sec. IV, Example 1, case 1",
    "None possible: a statement about the design process.",
    CMD.format("C16"),
    judge=judge_tuning,
)
def _measure_nothing(runs: RunCache) -> dict[str, Any]:
    return {}
