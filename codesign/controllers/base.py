"""The one protocol every controller follows, and the registry that names them.

A controller is built from its validated parameters and the :class:`NominalModel` (never
``Δ`` or ``f``), is :meth:`reset` before a run, and maps each measured state to an input::

    out = controller.step(k, x)      # StepOutput(u, s, extra)

``extra`` is per-step telemetry (CSV columns after ``k, x…, u…, s…``); ``summary()`` gives
run-level counters (fallbacks, failures) that go to metrics.json.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, is_dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from codesign.errors import ConfigError
from codesign.params import parse_params
from codesign.plant import NominalModel

__all__ = [
    "StepOutput",
    "Controller",
    "ControllerSpec",
    "CONTROLLERS",
    "register_controller",
    "make_controller",
    "jsonable",
]


@dataclass
class StepOutput:
    u: np.ndarray
    s: np.ndarray
    extra: dict[str, float | int | str] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    name: str
    #: extra telemetry column names, in order, that ``step`` fills in ``StepOutput.extra``
    columns: tuple[str, ...]

    def reset(self, x0: np.ndarray) -> None: ...

    def step(self, k: int, x: np.ndarray) -> StepOutput: ...

    def params(self) -> dict[str, Any]: ...

    def summary(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class ControllerSpec:
    name: str
    config: type
    factory: Callable[[Any, NominalModel, Mapping[str, Any]], Controller]
    description: str
    provenance: str


CONTROLLERS: dict[str, ControllerSpec] = {}


def register_controller(
    name: str, config: type, description: str, provenance: str
) -> Callable[[Callable[..., Controller]], Callable[..., Controller]]:
    """Register ``factory(config, model, context)``; ``context`` carries study-level facts a
    controller may use (``output`` matrix ``C``), never the true ``Δ`` or ``f``."""

    def deco(factory: Callable[..., Controller]) -> Callable[..., Controller]:
        CONTROLLERS[name] = ControllerSpec(name, config, factory, description, provenance)
        return factory

    return deco


def _load_builtin() -> None:
    """Import every module of this package once: each registers its controller."""
    import importlib
    import pkgutil

    import codesign.controllers as pkg

    for info in pkgutil.iter_modules(pkg.__path__):
        if info.name != "base":
            importlib.import_module(f"codesign.controllers.{info.name}")


def controller_spec(name: str) -> ControllerSpec:
    _load_builtin()
    if name not in CONTROLLERS:
        raise ConfigError("controllers", f"unknown controller {name!r} (known: {', '.join(sorted(CONTROLLERS))})")
    return CONTROLLERS[name]


def make_controller(
    name: str, params: Mapping[str, Any] | None, model: NominalModel, context: Mapping[str, Any] | None = None
) -> Controller:
    """Build a registered controller from its parameters on a nominal model.

    Parameters
    ----------
    name : str
        Registered controller name (``robust``, ``imsmc``, ``adaptive``, ``mfac``, …).
    params : Mapping, optional
        The controller's parameters; defaults for those not given.
    model : NominalModel
        ``plant.nominal()``: what the controller may know.
    context : Mapping, optional
        Study-level facts (``output``: the matrix ``C``), never ``Δ`` or ``f``.

    Returns
    -------
    Controller
        Ready for :func:`codesign.simulate`.

    Raises
    ------
    ConfigError
        An unknown controller or parameter, or a malformed value.
    """
    spec = controller_spec(name)
    config = parse_params(spec.config, params, prefix=name)
    return spec.factory(config, model, dict(context or {}))


def jsonable(value: Any) -> Any:
    """Parameters as JSON: arrays to nested lists, dataclasses to dicts."""
    if is_dataclass(value) and not isinstance(value, type):
        return {k: jsonable(v) for k, v in asdict(value).items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    return value
