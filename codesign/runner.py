"""Study → plant + controller → simulator → metrics: one run of a study, no I/O."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from codesign.controllers.base import make_controller
from codesign.metrics import compute_metrics
from codesign.simulate import Trajectory, simulate
from codesign.study import Study

__all__ = ["ControllerRun", "run_controller", "run_study"]


@dataclass
class ControllerRun:
    name: str
    trajectory: Trajectory
    metrics: dict[str, Any]

    @property
    def params(self) -> dict[str, Any]:
        return self.trajectory.params


def run_controller(study: Study, name: str) -> ControllerRun:
    model = study.plant.nominal()
    controller = make_controller(name, study.controller_params.get(name), model, study.context())
    traj = simulate(study.plant, controller, study.x0, study.steps, divergence=study.divergence,
                    options=study.simulator)
    metrics = compute_metrics(
        traj.x, traj.u, traj.s, study.plant.disturbance, study.metrics, traj.status, traj.stop_step
    )
    metrics.update(traj.summary)
    if study.simulator.u_max is not None or study.simulator.noise_std is not None:
        metrics["simulator"] = study.simulator.record()
    return ControllerRun(name=name, trajectory=traj, metrics=metrics)


def run_study(
    study: Study,
    controllers: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, ControllerRun]:
    out: dict[str, ControllerRun] = {}
    for name in controllers or study.controllers:
        if progress is not None:
            progress(name)
        out[name] = run_controller(study, name)
    return out
