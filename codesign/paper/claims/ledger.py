"""The ledger's machinery: :class:`Claim`, :class:`Entry`, the shared :class:`RunCache`, the
registry (:func:`register_claim`), :func:`evaluate` and the renderers.

A claim is registered by decorating its ``measure(runs) -> dict`` with its texts and its
pure ``judge(measured) -> (verdict, evidence)``; the section modules of
:mod:`codesign.paper.claims` do so next to their functions. The ledger lists the claims in id
order (C1, C2, …), whatever order the sections are imported in.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from codesign.runner import ControllerRun, run_controller
from codesign.study import Study, load_study
from codesign.tables import jsonable, round_floats

__all__ = [
    "VERDICTS",
    "Claim",
    "Entry",
    "RunCache",
    "Measure",
    "Judge",
    "register_claim",
    "registered_claims",
    "claim_ids",
    "evaluate",
    "ledger_markdown",
    "ledger_json",
    "write_ledger",
    "reproduce_extra",
]

VERDICTS = ("holds", "does-not-hold", "holds-for-another-reason", "not-testable")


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


Measure = Callable[[RunCache], dict[str, Any]]
Judge = Callable[[Mapping[str, Any]], tuple[str, str]]


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: its texts, its measurement and its judge (see :func:`register_claim`)."""

    id: str
    claim: str
    source: str
    criterion: str
    measure: Measure
    judge: Judge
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


_REGISTRY: dict[str, Claim] = {}


def register_claim(
    id: str, claim: str, source: str, criterion: str, command: str, judge: Judge
) -> Callable[[Measure], Measure]:
    """Decorator: register the decorated ``measure`` as claim ``id`` (returned unchanged).

    Parameters
    ----------
    id : str
        ``C<n>``; the ledger is ordered by ``n``.
    claim, source, criterion, command : str
        The claim's text, where the paper makes it, the criterion fixed before measuring and
        the command that re-checks it.
    judge : callable
        ``judge(measured) -> (verdict, evidence)``.

    Returns
    -------
    callable
        The decorator.
    """

    def decorate(measure: Measure) -> Measure:
        if id in _REGISTRY:
            raise ValueError(f"claim {id} registered twice")
        _REGISTRY[id] = Claim(id, claim, source, criterion, measure, judge, command)
        return measure

    return decorate


def registered_claims() -> tuple[Claim, ...]:
    """Every registered claim, in id order.

    Returns
    -------
    tuple of Claim
        C1, C2, …
    """
    return tuple(sorted(_REGISTRY.values(), key=lambda c: int(c.id[1:])))


def claim_ids() -> list[str]:
    """The registered claim ids, in ledger order.

    Returns
    -------
    list of str
        C1, C2, …
    """
    return [c.id for c in registered_claims()]


def evaluate(
    only: Sequence[str] | None = None,
    runs: RunCache | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Entry]:
    """Measure and judge the claims (all, or the ids in ``only``, in ledger order).

    Parameters
    ----------
    only : sequence of str, optional
        Claim ids (default: all).
    runs : RunCache, optional
        Runs to reuse.
    progress : callable, optional
        Receives one line per claim.

    Returns
    -------
    list of Entry
        The ledger, in id order.
    """
    from codesign.errors import ConfigError

    wanted = set(only or claim_ids())
    unknown = wanted - set(claim_ids())
    if unknown:
        raise ConfigError(
            "--only", f"unknown claim id(s) {', '.join(sorted(unknown))} (known: {', '.join(claim_ids())})"
        )
    runs = runs if runs is not None else RunCache()
    out = []
    for c in registered_claims():
        if c.id not in wanted:
            continue
        if progress:
            progress(f"[claims] {c.id}: {c.claim}")
        measured = c.measure(runs)
        verdict, evidence = c.judge(measured)
        assert verdict in VERDICTS, verdict
        out.append(
            Entry(c.id, c.claim, c.source, c.criterion, evidence, verdict, c.command, jsonable(measured, finite=True))
        )
    return out


def ledger_json(entries: Sequence[Entry]) -> str:
    """The ledger as a JSON list.

    Parameters
    ----------
    entries : sequence of Entry
        The ledger.

    Returns
    -------
    str
        ``claims.json``'s text.
    """
    return json.dumps(round_floats([asdict(e) for e in entries]), indent=2, ensure_ascii=False) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def ledger_markdown(entries: Sequence[Entry]) -> str:
    """The ledger as Markdown: the table, then the criteria.

    Parameters
    ----------
    entries : sequence of Entry
        The ledger.

    Returns
    -------
    str
        ``claims.md``'s text.
    """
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
    """``claims.md`` and ``claims.json`` into an existing folder.

    Parameters
    ----------
    folder : Path
        An existing folder.
    entries : sequence of Entry
        The ledger.

    Returns
    -------
    None
    """
    from codesign.results import write_text_atomic

    write_text_atomic(Path(folder) / "claims.md", ledger_markdown(entries))
    write_text_atomic(Path(folder) / "claims.json", ledger_json(entries))


def reproduce_extra(
    folder: Path, studies: Mapping[str, Study], results: Mapping[str, Mapping[str, ControllerRun]]
) -> None:
    """The ``extra`` hook of :func:`codesign.paper.reproduce.reproduce`: the ledger, reusing its runs.

    Parameters
    ----------
    folder : Path
        reproduce's output folder.
    studies : mapping
        ``{name: Study}``.
    results : mapping
        ``{study: {controller: ControllerRun}}``.

    Returns
    -------
    None
    """
    write_ledger(folder, evaluate(runs=RunCache(results)))
