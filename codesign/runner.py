"""Study → plant + controller → simulator → metrics: one run of a study, no I/O."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from codesign.controllers.base import CONTROLLERS, make_controller
from codesign.formulation import FORMULATIONS
from codesign.metrics import compute_metrics
from codesign.simulate import Trajectory, simulate
from codesign.solvers import SOLVERS
from codesign.study import Study

__all__ = ["ControllerRun", "plugin_modules", "run_controller", "run_study"]


@dataclass
class ControllerRun:
    name: str
    trajectory: Trajectory
    metrics: dict[str, Any]
    #: which module provided each plug-in: ``controller_module`` (and ``formulation_module``,
    #: ``solver_module`` when the parameters name a registered formulation or solver)
    modules: dict[str, str] = field(default_factory=dict)

    @property
    def params(self) -> dict[str, Any]:
        return self.trajectory.params


def run_controller(study: Study, name: str) -> ControllerRun:
    model = study.plant.nominal()
    controller = make_controller(name, study.controller_params.get(name), model, study.context())
    traj = simulate(study.plant, controller, study.x0, study.steps, divergence=study.divergence)
    metrics = compute_metrics(traj, study.metric_settings())
    metrics.update(traj.summary)
    return ControllerRun(name=name, trajectory=traj, metrics=metrics, modules=plugin_modules(name, traj.params))


def plugin_modules(controller: str, params: Mapping[str, Any]) -> dict[str, str]:
    """Which module provided a controller and the formulation and solver its parameters name.

    Parameters
    ----------
    controller : str
        A registered controller name.
    params : mapping
        Its parameters (``controller.params()``); ``formulation`` and ``solver`` keys that are
        registered names are looked up too.

    Returns
    -------
    dict
        ``controller_module`` and, where they apply, ``formulation_module`` and ``solver_module``.
    """
    out = {"controller_module": CONTROLLERS.module_of(controller)}
    for kind, registry in (("formulation", FORMULATIONS), ("solver", SOLVERS)):
        name = params.get(kind)
        out[f"{kind}_module"] = registry.module_of(name) if isinstance(name, str) else None
    return {k: v for k, v in out.items() if v is not None}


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
