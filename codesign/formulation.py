"""Formulations of the per-step co-design problem: a protocol and a registry by name.

A formulation turns the symbolic context of one step (:class:`codesign.context.SymbolicContext`:
decision variables, data window, the previous solution, plant matrices, helper expressions)
into a :class:`codesign.spec.ProblemSpec` (residual and/or objective, constraints, bounds,
slacks, soft constraints): ``build(ctx: SymbolicContext) -> ProblemSpec``. What it returns is
validated before any run (:func:`codesign.spec.check_spec`; errors name the formulation and its
module).

Built-ins are the modules of the top-level package ``formulations/``; third-party packages
add theirs through the entry-point group ``codesign.formulations`` (the entry point loads a
module that calls :func:`register_formulation`, or a :class:`FormulationSpec`); an entry point
that fails to load is skipped with a warning naming it. Studies and the CLI use the
*registered* name (``imsmc.formulation``), never the entry point's own name, which only
says which module to import. A new formulation is one small module:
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

from codesign.context import SymbolicContext
from codesign.errors import ConfigError
from codesign.params import parse_params
from codesign.spec import ProblemSpec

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

    def build(self, ctx: SymbolicContext) -> ProblemSpec: ...


@dataclass(frozen=True)
class FormulationSpec:
    """A registered formulation: ``build(ctx) -> ProblemSpec``, ``ctx.params`` an instance of
    ``config`` (a frozen dataclass of :func:`codesign.params.param` fields)."""

    name: str
    config: type
    build: Callable[[SymbolicContext], ProblemSpec]
    description: str
    provenance: str = ""


FORMULATIONS: dict[str, FormulationSpec] = {}
Builder = Callable[[SymbolicContext], ProblemSpec]
_loaded = False


def register_formulation(
    name: str, config: type = NoParams, description: str = "", provenance: str = ""
) -> Callable[[Builder], Builder]:
    """Decorator: register ``build(ctx) -> ProblemSpec`` under ``name``."""

    def deco(build: Builder) -> Builder:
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
