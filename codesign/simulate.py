"""The closed loop: ``x(k+1) = (A + ΔA) x(k) + B u(k) + f(k)`` for ``K`` steps.

The controller sees the measured state and its own history only. A run whose state leaves
``‖x‖ ≤ divergence`` (default 1e6) or turns non-finite stops there with status
``diverged``; what was simulated up to that step is kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from codesign.controllers.base import Controller
from codesign.plant import Plant

__all__ = ["Trajectory", "simulate", "DIVERGENCE_THRESHOLD"]

DIVERGENCE_THRESHOLD = 1e6


@dataclass
class Trajectory:
    """``x`` has ``steps + 1`` rows (x(0)…x(K)); ``u``, ``s`` and each ``extra`` column ``K`` rows.
    When the run diverged at step ``stop_step``, ``K = stop_step``."""

    controller: str
    x: np.ndarray
    u: np.ndarray
    s: np.ndarray
    extra: dict[str, list[Any]]
    status: str  # "ok" | "diverged"
    stop_step: int | None
    wall_s: float
    params: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return self.u.shape[0]


def simulate(
    plant: Plant,
    controller: Controller,
    x0: np.ndarray,
    steps: int,
    divergence: float = DIVERGENCE_THRESHOLD,
) -> Trajectory:
    nx, nu = plant.nx, plant.nu
    xs = np.zeros((steps + 1, nx))
    us = np.zeros((steps, nu))
    ss = np.zeros((steps, nu))
    extra: dict[str, list[Any]] = {c: [] for c in controller.columns}
    x = np.asarray(x0, dtype=float).copy()
    xs[0] = x
    controller.reset(x)
    status, stop = "ok", None
    t0 = time.perf_counter()
    k = 0
    for k in range(steps):
        out = controller.step(k, x.copy())
        us[k], ss[k] = out.u, out.s
        for c in controller.columns:
            extra[c].append(out.extra.get(c, ""))
        x = plant.step(x, out.u, k)
        xs[k + 1] = x
        if not np.all(np.isfinite(x)) or np.linalg.norm(x) > divergence:
            status, stop = "diverged", k + 1
            break
    wall = time.perf_counter() - t0
    K = stop if stop is not None else steps
    # telemetry a controller computes for the whole run at once, after it (diagnostics)
    finish = getattr(controller, "finish_columns", None)
    if finish is not None:
        extra.update(finish())
    return Trajectory(
        controller=controller.name,
        x=xs[: K + 1],
        u=us[:K],
        s=ss[:K],
        extra={c: v[:K] for c, v in extra.items()},
        status=status,
        stop_step=stop,
        wall_s=wall,
        params=controller.params(),
        summary=controller.summary(),
    )
