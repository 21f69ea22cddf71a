"""Formulations of the per-step co-design problem: a protocol and a registry by name.

A formulation turns the symbolic context of one step (:class:`codesign.problem.SymbolicContext`:
decision variables, data window, plant matrices, helper expressions) into a
:class:`codesign.problem.ProblemSpec` (residual and/or objective, constraints, bounds).

Built-ins are the modules of the top-level package ``formulations/``; third-party packages
add theirs through the entry-point group ``codesign.formulations`` (the entry point loads a
module that calls :func:`register_formulation`, or a :class:`FormulationSpec`); an entry point
that fails to load is skipped with a warning naming it. A new formulation is one small module:
docs/formulations.md has a worked example (a proximal term on the previous step's w), which
tests/test_formulations.py executes from the docs so that it cannot rot.

Its parameters come from the study table ``[imsmc.formulation_params]``.
"""

from __future__ import annotations

import importlib
import pkgutil
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Protocol, runtime_checkable

from codesign.errors import ConfigError
from codesign.params import parse_params

__all__ = [
    "ENTRY_POINT_GROUP",
    "FORMULATIONS",
    "Formulation",
    "FormulationSpec",
    "NoParams",
    "available_formulations",
    "formulation_spec",
    "parse_formulation_params",
    "register_formulation",
]

ENTRY_POINT_GROUP = "codesign.formulations"
PARAMS_FIELD = "imsmc.formulation_params"


@dataclass(frozen=True)
class NoParams:
    """The parameters of a formulation that has none."""


@runtime_checkable
class Formulation(Protocol):
    name: str
    config: type
    description: str

    def build(self, ctx: Any) -> Any: ...


@dataclass(frozen=True)
class FormulationSpec:
    """A registered formulation: ``build(ctx) -> ProblemSpec``, ``ctx.params`` an instance of
    ``config`` (a frozen dataclass of :func:`codesign.params.param` fields)."""

    name: str
    config: type
    build: Callable[[Any], Any]
    description: str
    provenance: str = ""


FORMULATIONS: dict[str, FormulationSpec] = {}
_loaded = False


def register_formulation(
    name: str, config: type = NoParams, description: str = "", provenance: str = ""
) -> Callable[[Callable[[Any], Any]], Callable[[Any], Any]]:
    """Decorator: register ``build(ctx) -> ProblemSpec`` under ``name``.

    Parameters
    ----------
    name : str
        The formulation's name (``imsmc.formulation = "<name>"``).
    config : type, optional
        A frozen dataclass of :func:`codesign.params.param` fields: its parameters, given as
        ``imsmc.formulation_params`` and passed as ``ctx.params``.
    description : str, optional
        One line (default: the build function's docstring).
    provenance : str, optional
        Where it comes from (the paper, a reading, an extension).

    Returns
    -------
    callable
        The decorator; it returns ``build`` unchanged.
    """

    def deco(build: Callable[[Any], Any]) -> Callable[[Any], Any]:
        FORMULATIONS[name] = FormulationSpec(
            name, config, build, description or (build.__doc__ or "").strip(), provenance
        )
        return build

    return deco


def _load() -> None:
    """Import the built-ins (``formulations/*``) and the entry points, once."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    import formulations as pkg

    for info in pkgutil.iter_modules(pkg.__path__):
        importlib.import_module(f"formulations.{info.name}")
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            obj = ep.load()
        except Exception as exc:  # noqa: BLE001 - one broken plug-in must not hide the others
            warnings.warn(
                f"{ENTRY_POINT_GROUP}: entry point {ep.name!r} failed to load "
                f"({type(exc).__name__}: {exc})",
                stacklevel=2,
            )
            continue
        if isinstance(obj, FormulationSpec):
            FORMULATIONS.setdefault(obj.name, obj)


def available_formulations() -> dict[str, FormulationSpec]:
    _load()
    return dict(FORMULATIONS)


def formulation_spec(
    name: str | FormulationSpec, field: str = "imsmc.formulation"
) -> FormulationSpec:
    if isinstance(name, FormulationSpec):
        return name
    _load()
    if name not in FORMULATIONS:
        raise ConfigError(
            field, f"unknown formulation {name!r} (known: {', '.join(sorted(FORMULATIONS))})"
        )
    return FORMULATIONS[name]


def parse_formulation_params(
    spec: FormulationSpec, values: Mapping[str, Any] | None, prefix: str = PARAMS_FIELD
) -> Any:
    """The formulation's config from its parameter table; errors name ``prefix.key``."""
    return parse_params(spec.config, values, prefix=prefix)
