"""Closed-loop metrics, defined on a trajectory and the study's :class:`MetricSettings`.

``compute_metrics(traj, settings)``: ``traj`` is any run with ``x``, ``u``, ``s``, ``status``
and ``stop_step`` (:class:`codesign.simulate.Trajectory`, the compiled loop's runs);
``settings`` holds the settling tolerance, the band on ``s`` and the disturbance windows,
built from a study by :meth:`codesign.study.Study.metric_settings`.

With ``n(k) = ‖x(k)‖₂`` and ``tol`` the settling tolerance:

- ``settling_step``: the first ``k`` after which ``n`` stays ``≤ tol`` until the next
  disturbance window starts (or the end of the run); ``None`` if it never does.
- ``iae`` = Σₖ n(k), ``ise`` = Σₖ n(k)² over k = 0…K.
- ``energy`` = Σₖ ‖u(k)‖₂²; ``chattering`` = Σₖ ‖u(k) − u(k−1)‖₁ (total variation of u).
- ``max_abs_u`` = maxₖ ‖u(k)‖_∞.
- ``reaching_step``: the first ``k`` with ``‖s(k)‖ ≤ Omega``.
- For each window ``[a, b]``: ``peak`` = max n(k) for ``a ≤ k < next window`` and
  ``recovery_step``: the first ``k > b`` from which ``n ≤ tol`` until the next window;
  ``recovery_steps = recovery_step − b``.
- ``final_norm`` = n(K); ``status`` and ``stop_step`` from the simulator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from codesign.errors import ConfigError
from codesign.params import nonnegative, param, parse_params, positive
from codesign.plant import DisturbanceWindow

__all__ = ["ClosedLoopRun", "MetricSettings", "MetricsConfig", "compute_metrics", "settled_from"]


@dataclass(frozen=True)
class MetricsConfig:
    """Settings of the closed-loop metrics.

    Parameters
    ----------
    tol : float
        Settling tolerance on ``‖x‖`` (> 0).
    Omega : float
        Band on ``‖s‖`` for the reaching step (≥ 0).
    """

    tol: float = param(0.05, positive, "settling tolerance on ‖x‖")
    Omega: float = param(0.05, nonnegative, "band on ‖s‖ for the reaching step")


@dataclass(frozen=True)
class MetricSettings:
    """Everything the metrics take besides the trajectory, validated on construction.

    Parameters
    ----------
    tol : float
        Settling tolerance on ``‖x‖`` (> 0).
    Omega : float
        Band on ``‖s‖`` for the reaching step (≥ 0).
    windows : sequence of DisturbanceWindow
        The disturbance windows of the run's plant; kept sorted by start.
    """

    tol: float = MetricsConfig.tol
    Omega: float = MetricsConfig.Omega
    windows: tuple[DisturbanceWindow, ...] = ()

    def __post_init__(self) -> None:
        # the [metrics] table's own checks, so the two cannot disagree
        parse_params(MetricsConfig, {"tol": self.tol, "Omega": self.Omega}, prefix="metrics")
        windows = tuple(self.windows)
        if not all(isinstance(w, DisturbanceWindow) for w in windows):
            raise ConfigError("disturbance", "expected DisturbanceWindow entries for the metrics")
        object.__setattr__(self, "windows", tuple(sorted(windows, key=lambda w: w.start)))

    @classmethod
    def from_config(cls, config: MetricsConfig, windows: Sequence[DisturbanceWindow] = ()) -> MetricSettings:
        """The settings from a study's ``[metrics]`` table and its plant's disturbance windows.

        Parameters
        ----------
        config : MetricsConfig
            The parsed ``[metrics]`` table.
        windows : sequence of DisturbanceWindow
            The disturbance windows.

        Returns
        -------
        MetricSettings
        """
        return cls(config.tol, config.Omega, tuple(windows))


class ClosedLoopRun(Protocol):
    """What :func:`compute_metrics` reads from a run: ``x`` (K+1 rows), ``u`` and ``s`` (K rows)."""

    x: np.ndarray
    u: np.ndarray
    s: np.ndarray
    status: str
    stop_step: int | None


def settled_from(norms: np.ndarray, start: int, end: int, tol: float) -> int | None:
    """The first ``k`` in ``[start, end)`` with ``norms[j] ≤ tol`` for every ``j`` in ``[k, end)``."""
    end = min(end, len(norms))
    if end <= start:
        return None
    above = np.nonzero(norms[start:end] > tol)[0]
    if above.size == 0:
        return start
    k = start + int(above[-1]) + 1
    return k if k < end else None


def compute_metrics(traj: ClosedLoopRun, settings: MetricSettings) -> dict[str, Any]:
    """The metrics of the module docstring for one run.

    Parameters
    ----------
    traj : ClosedLoopRun
        The run (:class:`codesign.simulate.Trajectory` or a compiled run).
    settings : MetricSettings
        Tolerance, band and disturbance windows.

    Returns
    -------
    dict
        ``status``, ``stop_step``, ``settling_step``, ``iae``, ``ise``, ``energy``,
        ``chattering``, ``max_abs_u``, ``final_norm``, ``reaching_step`` and per window
        ``disturbances``.
    """
    x, u, s, windows = traj.x, traj.u, traj.s, settings.windows
    n = np.linalg.norm(x, axis=1)
    starts = [w.start for w in windows]
    first_dist = starts[0] if starts else len(n)
    out: dict[str, Any] = {
        "status": traj.status,
        "stop_step": traj.stop_step,
        "settling_step": settled_from(n, 0, first_dist, settings.tol),
        "iae": float(n.sum()),
        "ise": float((n**2).sum()),
        "energy": float((u**2).sum()),
        "chattering": float(np.abs(np.diff(u, axis=0)).sum()),
        "max_abs_u": float(np.abs(u).max()) if u.size else 0.0,
        "final_norm": float(n[-1]),
    }
    sn = np.linalg.norm(s, axis=1)
    hit = np.nonzero(sn <= settings.Omega)[0]
    out["reaching_step"] = int(hit[0]) if hit.size else None
    per_window = []
    for w in windows:
        nxt = min([a for a in starts if a > w.stop], default=len(n))
        seg = n[w.start : nxt]
        rec = settled_from(n, w.stop + 1, nxt, settings.tol)
        per_window.append(
            {
                "start": w.start,
                "stop": w.stop,
                "peak": float(seg.max()) if seg.size else None,
                "recovery_step": rec,
                "recovery_steps": None if rec is None else rec - w.stop,
            }
        )
    out["disturbances"] = per_window
    return out
