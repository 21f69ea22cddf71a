"""What the claims' measurements and judges share: the studies, the surrogate law, the texts,
and the reason check (:func:`reason_checked`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from codesign.paper.ablation import VARIANTS, law_extent, variant_overrides
from codesign.runner import ControllerRun

HOLDS, FAILS, OTHER, UNTESTABLE = "holds", "does-not-hold", "holds-for-another-reason", "not-testable"

CASE1, CASE2, EX2 = "example1-case1", "example1-case2", "example2"
DIST_START, DIST_STOP = 50, 95  # the burst of Section IV, k = 50 … 95
#: the robust law with Algorithm 1's μ0 rule and G ≡ 0: what IMSMC's zero start reduces to
SURROGATE = ("robust", tuple(variant_overrides(next(v for v in VARIANTS if v.name == "robust+mu0-G0"))))
MU0_RULE = ("robust", ('robust.mu0_rule="deadbeat-clipped"',))
WARM = ("imsmc", ('imsmc.init="warm"',))
RECONSTRUCTED = "for our reconstruction of the baseline (docs/baselines.md)"


def fmt_settle(v: int | None) -> str:
    """A settling step for the evidence.

    Parameters
    ----------
    v : int or None
        A settling step.

    Returns
    -------
    str
        ``k = v`` or ``never``.
    """
    return "never" if v is None else f"k = {v}"


def fmt_steps(v: int | None) -> str:
    """A number of steps for the evidence.

    Parameters
    ----------
    v : int or None
        A number of steps.

    Returns
    -------
    str
        ``v steps`` or ``never``.
    """
    return "never" if v is None else f"{v} steps"


def recovery_of(run: ControllerRun) -> int | None:
    """The recovery steps after the burst.

    Parameters
    ----------
    run : ControllerRun
        One run.

    Returns
    -------
    int or None
        Recovery steps after the first disturbance window.
    """
    return (run.metrics.get("disturbances") or [{}])[0].get("recovery_steps")


def imsmc_shape(run: ControllerRun) -> dict[str, Any]:
    """How much of IMSMC was used: max |G(k+1)|, max |L|, status.

    Parameters
    ----------
    run : ControllerRun
        One run.

    Returns
    -------
    dict
        ``max_abs_G``, ``max_abs_L``, ``status``.
    """
    max_G, max_L = law_extent(run)
    return {"max_abs_G": max_G, "max_abs_L": max_L, "status": run.metrics["status"]}


def degenerate(d: Mapping[str, Any]) -> bool:
    """IMSMC used no co-designed surface and no input mapping at any step.

    Parameters
    ----------
    d : mapping
        The claim's measurement.

    Returns
    -------
    bool
        True if max |G| and max |L| are both 0.
    """
    return d.get("max_abs_G") == 0.0 and d.get("max_abs_L") == 0.0


def reason_text(d: Mapping[str, Any], what: str) -> str:
    """The evidence that the surrogate law explains the number.

    Parameters
    ----------
    d : mapping
        The claim's measurement.
    what : str
        The number the surrogate law reproduces.

    Returns
    -------
    str
        The evidence sentence.
    """
    return (
        f"IMSMC used G(k+1) = 0 and L = 0 at every step (max |G| = {d['max_abs_G']:g}, max |L| = "
        f"{d['max_abs_L']:g}): it is the robust law with G ≡ 0 and Algorithm 1's clipped deadbeat μ0. "
        f"That law, with no learning and no input mapping, gives {what} too."
    )


def worse(a: int | None, b: int | None) -> bool:
    """Recovery ``a`` strictly worse than ``b`` ("never" is the worst).

    Parameters
    ----------
    a, b : int or None
        Recovery steps (``None``: never).

    Returns
    -------
    bool
        Whether ``a`` is strictly worse.
    """
    if a is None:
        return b is not None
    return b is not None and a > b


CMD = "codesign claims --only {}"
SETTLE_TEXT = "settling step = first k after which ‖x(k)‖ ≤ 0.05 until the disturbance at k = 50 (metrics.tol)"
REASON_TEXT = (
    " Reason check: if the G(k+1) and L the IMSMC law used are all 0 and the robust law with Algorithm 1's μ0 "
    "rule and G ≡ 0 (no learning) gives the same number, the verdict is holds-for-another-reason."
)
IMSMC_TEXT = (
    "IMSMC = `imsmc` defaults (formulation paper, gauss-newton, zero start as the paper's remark, N = 2, Ω = 0.05)"
)


def reason_checked(d: Mapping[str, Any], text: str, met: bool, same_as_surrogate: bool, what: str) -> tuple[str, str]:
    """The verdict of an "IMSMC does better" claim: ``does-not-hold`` unless ``met``;
    ``holds-for-another-reason`` when IMSMC used no surface and no mapping (:func:`degenerate`)
    and the surrogate law gives the same number (``same_as_surrogate``); else ``holds``.

    Parameters
    ----------
    d : mapping
        The measurement (with ``max_abs_G`` and ``max_abs_L``).
    text : str
        The evidence so far.
    met : bool
        Whether the claim's criterion is met.
    same_as_surrogate : bool
        Whether the surrogate law reproduces IMSMC's number.
    what : str
        The number, for the evidence (e.g. ``"settling at k = 9"``).

    Returns
    -------
    (str, str)
        Verdict and evidence.
    """
    if not met:
        return FAILS, text
    if degenerate(d) and same_as_surrogate:
        return OTHER, f"{text} {reason_text(d, what)}"
    return HOLDS, text
