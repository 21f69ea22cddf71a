"""The formulations study: ``codesign run formulations-compare`` (a study with a ``[compare]`` table).

A compare study names the axes of a grid instead of a plant::

    name = "formulations-compare"
    [compare]
    studies = ["example1-case1", "example1-case2"]   # the cases (built-in studies or TOML paths)
    formulations = "all"                              # or a list; "all" = every registered one
    solvers = ["gauss-newton", "lm", "ipopt", "sqpmethod"]
    inits = ["zero", "warm"]
    workers = 2                                        # local processes (1 = in this process)
    [compare.formulation_params.bounded-g]             # per-formulation parameters (optional)
    bound = 1.0

Every formulation × solver × init × case runs ``imsmc`` once; a solver that refuses a
formulation (:class:`codesign.errors.SolverError`) is left out and listed. ``--set compare.KEY=V``
changes an axis; any other ``--set`` is applied to every case (``--set steps=100``).

Output folder: ``compare.csv`` (deterministic: no timings), ``compare.timing.csv`` (median
per-step solver time), ``compare.md`` (the table, timing included), ``compare-summary.md``
(outcome per formulation × case × solver, one table per init), ``compare.png``,
``study.toml``, ``provenance.json``; written atomically.
"""

from __future__ import annotations

import copy
import io
import math
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from codesign.commands.common import progress
from codesign.errors import ConfigError, SolverError
from codesign.study import parse_override

NAME = ""  # a helper of `codesign run`, not a subcommand

__all__ = ["COLUMNS", "compare_rows", "markdown", "pivot_markdown", "run_compare"]

#: compare.csv columns (deterministic); ``median_solve_us`` goes to compare.timing.csv
COLUMNS = (
    "case", "formulation", "solver", "init", "handling", "status", "settling_step", "iae",
    "chattering", "max_abs_u", "max_G_norm", "fallback_steps", "ill_posed_steps", "unattained_steps",
)
KEYS = {"studies", "formulations", "solvers", "inits", "workers", "formulation_params"}


def _axes(table: Mapping[str, Any]) -> dict[str, Any]:
    from codesign.formulation import available_formulations

    for key in table:
        if key not in KEYS:
            raise ConfigError(f"compare.{key}", f"unknown key (known: {', '.join(sorted(KEYS))})")
    out: dict[str, Any] = {}
    for key, default in (
        ("studies", ["example1-case1", "example1-case2"]),
        ("solvers", ["gauss-newton", "lm", "ipopt", "sqpmethod"]),
        ("inits", ["zero", "warm"]),
        ("formulations", "all"),
    ):
        v = table.get(key, default)
        if key == "formulations" and v == "all":
            v = sorted(available_formulations())
        if isinstance(v, str):
            v = [t.strip() for t in v.split(",") if t.strip()]
        if not isinstance(v, list) or not v or not all(isinstance(t, str) for t in v):
            raise ConfigError(f"compare.{key}", f"expected a non-empty list of names, got {v!r}")
        out[key] = v
    workers = table.get("workers", 2)
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ConfigError("compare.workers", f"expected an integer >= 1, got {workers!r}")
    out["workers"] = workers
    fp = table.get("formulation_params", {})
    if not isinstance(fp, Mapping):
        raise ConfigError("compare.formulation_params", "expected a table of tables")
    out["formulation_params"] = {k: dict(v) for k, v in fp.items()}
    return out


def _cell_overrides(formulation: str, solver: str, init: str, fparams: Mapping[str, Any]) -> list[str]:
    import json

    sets = [f'imsmc.formulation="{formulation}"', f'imsmc.solver="{solver}"', f'imsmc.init="{init}"']
    sets += [f"imsmc.formulation_params.{k}={json.dumps(v)}" for k, v in fparams.items()]
    return sets


def _run_cell(cell: tuple[str, str, str, str, list[str]]) -> dict[str, Any]:
    """One imsmc run; never raises (a crash is a row with status ``failed: …``)."""
    from codesign.runner import run_controller
    from codesign.study import load_study

    case, formulation, solver, init, sets = cell
    row: dict[str, Any] = {"case": case, "formulation": formulation, "solver": solver, "init": init}
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # case 2's Δ = 2 lies outside ΔᵀΔ ≤ I on purpose
            study = load_study(case, sets, warn=False)
            run = run_controller(study, "imsmc")
    except SolverError as exc:
        return {**row, "refused": str(exc)}
    except Exception as exc:  # noqa: BLE001 - one failing cell is a row, not a lost study
        return {**row, "status": f"failed: {type(exc).__name__}: {str(exc).splitlines()[0][:120]}"}
    m, tr = run.metrics, run.trajectory
    handling = sorted(
        {f"{need}:{how}" for h in run.params["solver_handling"].values() for need, how in h.items()
         if how != "native"}
    )
    solve_us = np.asarray(tr.extra.get("solve_us", []), dtype=float)
    return {
        **row,
        "handling": ";".join(handling) or "native",
        "status": "ok" if m["status"] == "ok" else f"diverged at k={m['stop_step']}",
        "settling_step": m["settling_step"],
        "iae": m["iae"],
        "chattering": m["chattering"],
        "max_abs_u": m["max_abs_u"],
        "max_G_norm": m["max_G_norm"],
        "fallback_steps": m["fallback_steps"],
        "ill_posed_steps": m.get("ill_posed_steps"),
        "unattained_steps": m.get("unattained_steps"),
        "median_solve_us": float(np.median(solve_us)) if solve_us.size else math.nan,
    }


def compare_rows(table: Mapping[str, Any], case_overrides: Sequence[str] = ()) -> tuple[list[dict], list[dict]]:
    """``(rows, refused)`` for the grid of a ``[compare]`` table, in axis order."""
    ax = _axes(table)
    cells = [
        (case, f, s, i, [*case_overrides, *_cell_overrides(f, s, i, ax["formulation_params"].get(f, {}))])
        for case in ax["studies"] for f in ax["formulations"] for s in ax["solvers"] for i in ax["inits"]
    ]
    progress(f"[compare] {len(cells)} runs on {ax['workers']} worker(s) …")
    if ax["workers"] == 1:
        results = [_run_cell(c) for c in cells]
    else:
        with ProcessPoolExecutor(max_workers=ax["workers"]) as pool:
            results = list(pool.map(_run_cell, cells, chunksize=2))
    rows = [r for r in results if "refused" not in r]
    refused = [r for r in results if "refused" in r]
    return rows, refused


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "never"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.{digits}g}"
    return str(v)


def csv_text(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    buf.write(",".join(columns) + "\n")
    for r in rows:
        vals = []
        for c in columns:
            v = r.get(c, "")
            vals.append(repr(float(v)) if isinstance(v, float) else ("" if v is None else str(v)))
        buf.write(",".join(vals) + "\n")
    return buf.getvalue()


def markdown(rows: Sequence[Mapping[str, Any]], refused: Sequence[Mapping[str, Any]] = ()) -> str:
    head = ["case", "formulation", "solver", "init", "settling", "IAE", "chattering", "max abs u",
            "max norm G", "failures", "ill-posed", "status", "median solve us", "handling"]
    keys = ["case", "formulation", "solver", "init", "settling_step", "iae", "chattering", "max_abs_u",
            "max_G_norm", "fallback_steps", "ill_posed_steps", "status", "median_solve_us", "handling"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in rows:
        cells = [_fmt(r.get(k)) if k != "median_solve_us" else _fmt(r.get(k), 2) for k in keys]
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    for r in refused:
        lines.append(f"\nRefused: {r['case']} {r['formulation']} × {r['solver']}: {r['refused']}")
    return "\n".join(lines) + "\n"


def _cell(r: Mapping[str, Any]) -> str:
    if r["status"] != "ok":
        return r["status"].replace("diverged at k=", "div@")
    settle = "never" if r.get("settling_step") is None else f"k={r['settling_step']}"
    return f"{settle}, ‖G‖≤{_fmt(r.get('max_G_norm'), 2)}"


def pivot_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """One table per init policy: formulation × (case, solver), each cell the outcome
    (settling step and max ‖G‖, or the divergence step): the README's summary."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    out = []
    for init in dict.fromkeys(r["init"] for r in rows):
        cells = {(r["formulation"], r["case"], r["solver"]): _cell(r) for r in rows if r["init"] == init}
        cols = [(c, s) for c in cases for s in solvers]
        out.append(f"**init = {init}** (cell: settling step and max ‖G(k+1)‖_F, or div@k)\n")
        out.append("| formulation | " + " | ".join(f"{c.replace('example1-', '')} {s}" for c, s in cols) + " |")
        out.append("|---" * (len(cols) + 1) + "|")
        for f in dict.fromkeys(r["formulation"] for r in rows):
            out.append(f"| {f} | " + " | ".join(cells.get((f, c, s), "refused") for c, s in cols) + " |")
        out.append("")
    return "\n".join(out)


def figure(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Per case: log10 max ‖G‖ as a heat map (formulation × solver/init), settling step or
    'div' written in each cell."""
    from codesign.figures import DPI, plt  # the shared settings: TrueType fonts, 300 dpi

    cases = list(dict.fromkeys(r["case"] for r in rows))
    forms = list(dict.fromkeys(r["formulation"] for r in rows))
    cols = list(dict.fromkeys((r["solver"], r["init"]) for r in rows))
    fig, axes = plt.subplots(1, len(cases), figsize=(1.1 * len(cols) * len(cases) + 2, 0.5 * len(forms) + 2),
                             squeeze=False)
    for ax, case in zip(axes[0], cases, strict=True):
        Z = np.full((len(forms), len(cols)), np.nan)
        for r in rows:
            if r["case"] != case or "max_G_norm" not in r:
                continue
            i, j = forms.index(r["formulation"]), cols.index((r["solver"], r["init"]))
            Z[i, j] = math.log10(max(r["max_G_norm"], 1e-3))
            txt = "div" if r["status"] != "ok" else _fmt(r["settling_step"])
            ax.text(j, i, txt, ha="center", va="center", fontsize=7)
        im = ax.imshow(Z, cmap="viridis", vmin=-1, vmax=5, aspect="auto")
        ax.set_xticks(range(len(cols)), [f"{s}\n{i}" for s, i in cols], fontsize=7)
        ax.set_yticks(range(len(forms)), forms, fontsize=8)
        ax.set_title(f"{case}: log10 max ||G||, text = settling step", fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    plt.close(fig)


def run_compare(data: Mapping[str, Any], overrides: Sequence[str], out: Path | None, force: bool,
                no_plot: bool) -> int:
    """``codesign run`` for a study with a ``[compare]`` table."""
    import tomli_w

    from codesign.results import atomic_dir, provenance, write_json, write_text_atomic

    data = copy.deepcopy(dict(data))
    case_sets = []
    for text in overrides:
        path, value = parse_override(text)
        if path[0] == "compare" and len(path) > 1:
            node = data["compare"]
            for part in path[1:-1]:
                node = node.setdefault(part, {})
            node[path[-1]] = value
        else:
            case_sets.append(text)
    rows, refused = compare_rows(data["compare"], case_sets)
    name = str(data.get("name", "compare"))
    target = out or Path("runs") / name
    timing_rows = [{k: r.get(k) for k in ("case", "formulation", "solver", "init", "median_solve_us")} for r in rows]
    with atomic_dir(target, force=force) as tmp:
        write_text_atomic(tmp / "compare.csv", csv_text(rows, COLUMNS))
        write_text_atomic(tmp / "compare.timing.csv",
                          csv_text(timing_rows, ("case", "formulation", "solver", "init", "median_solve_us")))
        write_text_atomic(tmp / "compare.md", markdown(rows, refused))
        write_text_atomic(tmp / "compare-summary.md", pivot_markdown(rows))
        write_text_atomic(tmp / "study.toml", tomli_w.dumps({**data, "case_overrides": case_sets}))
        write_json(tmp / "provenance.json", provenance(extra={"runs": len(rows), "refused": len(refused)}))
        if not no_plot:
            figure(rows, tmp / "compare.png")
    progress(f"wrote {target} ({len(rows)} runs, {len(refused)} refused)")
    return 0
