"""Ablation of the co-design IMSMC law: which ingredient makes it faster than the robust law?

IMSMC (Algorithm 1) differs from the robust law of Lemma 2 (UBS-10) in three ingredients:

1. **μ0 rule**: a time-varying μ0(k) from UBS-20, clipped into (0, 1) (Algorithm 1 step 2),
   instead of the fixed μ0 = 0.1;
2. **surface**: the co-designed ``G(k+1)`` instead of Lemma 1's fixed ``G``;
3. **input mapping**: the term ``U(k−1)L`` of UBS-16 and the reduced uncertainty
   ``ΔA δx``, ``δx = x − X(k−1)L`` (UBS-13, UBS-14), instead of ``ΔA x``.

:data:`VARIANTS` adds them to the robust law one at a time and together, and removes them
from IMSMC one at a time (``robust.mu0_rule = "deadbeat-clipped"``, ``robust.G = "zero"``,
the ``no-mapping`` and ``fixed-g`` formulations). :func:`run_ablation` runs every variant on
both Example 1 cases and on a Δ × x(0) sweep (:mod:`codesign.sweep`'s expansion and
executors) and returns the rows of the table; :func:`write_ablation` writes ``ablation.csv``,
``ablation_sweep.csv``, ``ablation.md`` and ``ablation.png`` into one folder, atomically.
"""

from __future__ import annotations

import csv
import io
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from codesign.runner import ControllerRun, run_controller
from codesign.study import Study, load_study

__all__ = [
    "Variant",
    "VARIANTS",
    "CASES",
    "SweepGrid",
    "FULL_GRID",
    "QUICK_GRID",
    "case_metrics",
    "law_extent",
    "steady_chattering",
    "variant_overrides",
    "run_cases",
    "run_sweep_grid",
    "run_ablation",
    "ablation_csv",
    "ablation_md",
    "write_ablation",
]

#: the two Example 1 studies (Δ = 0.8, Δ = 2)
CASES = ("example1-case1", "example1-case2")

#: steps at the end of a run over which steady-state chattering is measured
STEADY_STEPS = 50


@dataclass(frozen=True)
class Variant:
    """One law of the ablation: a controller with study overrides (dotted keys) and which of
    the three ingredients it has."""

    name: str
    controller: str
    sets: Mapping[str, Any]
    mu0: str  # "fixed 0.1" or "rule" (Algorithm 1)
    surface: str  # "G_lmi", "0" or "co-designed"
    mapping: bool  # input-mapping term U(k−1)L and δx = x − X(k−1)L
    note: str = ""


_RULE = {"robust.mu0_rule": "deadbeat-clipped"}

VARIANTS: tuple[Variant, ...] = (
    Variant("robust", "robust", {}, "fixed 0.1", "G_lmi", False, "Lemma 2 (UBS-10), the paper's baseline"),
    Variant("robust+mu0", "robust", _RULE, "rule", "G_lmi", False, "adds Algorithm 1's clipped deadbeat μ0"),
    Variant("robust-G0", "robust", {"robust.G": "zero"}, "fixed 0.1", "0", False, "surface s = x2 (G ≡ 0)"),
    Variant(
        "robust+mu0-G0",
        "robust",
        {**_RULE, "robust.G": "zero"},
        "rule",
        "0",
        False,
        "both; a closed-form second implementation of IMSMC's zero start",
    ),
    Variant(
        "imsmc-fixed-g",
        "imsmc",
        {"imsmc.formulation": "fixed-g"},
        "rule",
        "G_lmi",
        True,
        "IMSMC without the co-designed surface (G(k+1) ≡ G_lmi)",
    ),
    Variant(
        "imsmc-no-mapping",
        "imsmc",
        {"imsmc.formulation": "no-mapping"},
        "rule",
        "co-designed",
        False,
        "IMSMC with L ≡ 0, zero start",
    ),
    Variant(
        "imsmc-no-mapping-warm",
        "imsmc",
        {"imsmc.formulation": "no-mapping", "imsmc.init": "warm"},
        "rule",
        "co-designed",
        False,
        "IMSMC with L ≡ 0, warm start (G stays at G0 = G_lmi)",
    ),
    Variant("imsmc", "imsmc", {}, "rule", "co-designed", True, "the paper's IMSMC, zero start (its remark)"),
    Variant("imsmc-warm", "imsmc", {"imsmc.init": "warm"}, "rule", "co-designed", True, "IMSMC, warm start"),
)


def variant_overrides(v: Variant) -> list[str]:
    """The variant as ``--set KEY=VALUE`` strings (values as TOML)."""
    return [f"{k}={_toml(val)}" for k, val in v.sets.items()]


def _toml(v: Any) -> str:
    return f'"{v}"' if isinstance(v, str) else repr(v)


def steady_chattering(u: np.ndarray, steps: int = STEADY_STEPS) -> float:
    """Total variation ``Σ ‖u(k) − u(k−1)‖₁`` over the last ``steps`` inputs: the chattering of
    the quasi-sliding regime, without the reaching transient that dominates ``chattering``."""
    tail = u[-(steps + 1) :]
    return float(np.abs(np.diff(tail, axis=0)).sum())


def law_extent(run: ControllerRun) -> tuple[float, float]:
    """``(max |G|, max |L|)`` over the surfaces and mapping coefficients the law used."""
    extra = run.trajectory.extra
    g_cols = sorted(c for c in extra if c[0] == "G" and c[1:].isdigit())
    l_cols = sorted(c for c in extra if c[0] == "L" and c[1:].isdigit())
    if g_cols:
        G = np.column_stack([np.asarray(extra[c], dtype=float) for c in g_cols])
        L = np.column_stack([np.asarray(extra[c], dtype=float) for c in l_cols])
        return float(np.nanmax(np.abs(G))), float(np.nanmax(np.abs(L)))
    G = np.asarray(run.params.get("G", 0.0), dtype=float)  # a fixed surface (robust, adaptive)
    return float(np.abs(G).max()), 0.0


def case_metrics(run: ControllerRun) -> dict[str, Any]:
    """The numbers the ablation table shows for one run of an Example 1 case."""
    m = run.metrics
    dist = (m.get("disturbances") or [{}])[0]
    max_G, max_L = law_extent(run)
    return {
        "status": m["status"],
        "settling_step": m["settling_step"],
        "iae": m["iae"],
        "chattering": m["chattering"],
        "steady_chattering": steady_chattering(run.trajectory.u),
        "recovery_steps": dist.get("recovery_steps"),
        "peak": dist.get("peak"),
        "max_abs_G": max_G,
        "max_abs_L": max_L,
        "fallback_steps": m.get("fallback_steps"),
    }


def _study(case: str, v: Variant, steps: int | None = None) -> Study:
    extra = [] if steps is None else [f"steps={steps}"]
    return load_study(case, [*variant_overrides(v), *extra], warn=False)


def run_cases(
    variants: Sequence[Variant] = VARIANTS,
    cases: Sequence[str] = CASES,
    progress: Callable[[str], None] | None = None,
) -> dict[str, dict[str, ControllerRun]]:
    """``{case: {variant name: run}}``, in this process (a few seconds)."""
    out: dict[str, dict[str, ControllerRun]] = {}
    for case in cases:
        out[case] = {}
        for v in variants:
            if progress:
                progress(f"[{case}] {v.name}")
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")  # case 2 is outside ΔᵀΔ ≤ I on purpose
                out[case][v.name] = run_controller(_study(case, v), v.controller)
    return out


@dataclass(frozen=True)
class SweepGrid:
    """The sweep of the ablation: Δ on a grid × random x(0) (codesign.sweep semantics)."""

    study: str = "example1-case1"
    delta: tuple[float, float, int] = (-3.0, 3.0, 25)
    x0_samples: int = 4
    seed: int = 0
    overrides: tuple[str, ...] = field(default=())

    @property
    def runs_per_variant(self) -> int:
        return self.delta[2] * max(1, self.x0_samples)


FULL_GRID = SweepGrid()
QUICK_GRID = SweepGrid(delta=(-3.0, 3.0, 7), x0_samples=2)


def run_sweep_grid(
    grid: SweepGrid,
    variants: Sequence[Variant] = VARIANTS,
    jobs: int | None = None,
    executor: Any = None,
) -> list[dict[str, Any]]:
    """Every variant on the grid, one executor call for all of them; returns one dict per run:
    ``variant, delta, status, settling_step``.

    The variant's settings travel in each run config's ``set`` (single-valued ``vary``
    axes), so all variants share one base table and one pool of workers.
    """
    from codesign.sweep import auto_chunk_size, chunked
    from codesign.sweep.executors import ProcessExecutor, SerialExecutor
    from codesign.sweep.grid import SweepSpec, config_hash, expand

    base: dict[str, Any] | None = None
    items: list[tuple[str, dict[str, Any]]] = []
    owner: dict[str, str] = {}
    for v in variants:
        spec = SweepSpec(
            study=grid.study,
            overrides=grid.overrides,
            controllers=(v.controller,),
            delta_grid=grid.delta,
            x0_samples=grid.x0_samples,
            vary=tuple((k, (val,)) for k, val in v.sets.items()),
            seed=grid.seed,
        )
        b, configs = expand(spec)
        base = b if base is None else base
        for c in configs:
            h = config_hash(c)
            owner[h] = v.name
            items.append((h, c))
    assert base is not None
    if executor is None:
        executor = SerialExecutor() if jobs == 1 else ProcessExecutor(jobs)
    workers = getattr(executor, "jobs", 1)
    results: list[dict[str, Any]] = []
    for chunk in executor.run(base, chunked(items, auto_chunk_size(len(items), workers)), "python", False):
        results.extend(chunk)
    order = {h: i for i, (h, _) in enumerate(items)}
    results.sort(key=lambda r: order[r["config_hash"]])
    return [
        {
            "variant": owner[r["config_hash"]],
            "delta": float(r["config"]["delta"]),
            "status": r["status"],
            "settling_step": (r["metrics"] or {}).get("settling_step") if r["status"] == "ok" else None,
        }
        for r in results
    ]


def _sweep_summary(rows: Sequence[Mapping[str, Any]], name: str) -> dict[str, Any]:
    mine = [r for r in rows if r["variant"] == name]
    ok = [r for r in mine if r["status"] == "ok" and r["settling_step"] is not None]
    unit = [r for r in mine if abs(r["delta"]) <= 1.0]
    ok_unit = [r for r in ok if abs(r["delta"]) <= 1.0]
    steps = [r["settling_step"] for r in ok]
    return {
        "sweep_runs": len(mine),
        "sweep_success": len(ok) / len(mine) if mine else None,
        "sweep_success_unit": len(ok_unit) / len(unit) if unit else None,
        "sweep_diverged": sum(r["status"] == "diverged" for r in mine),
        "sweep_settling_median": float(np.median(steps)) if steps else None,
    }


CASE_FIELDS = ("settling_step", "iae", "steady_chattering", "recovery_steps", "status")
ROW_FIELDS = (
    "variant",
    "controller",
    "mu0",
    "surface",
    "mapping",
    *(f"case{i}_{f}" for i in (1, 2) for f in (*CASE_FIELDS, "max_abs_G", "max_abs_L")),
    "sweep_runs",
    "sweep_success",
    "sweep_success_unit",
    "sweep_diverged",
    "sweep_settling_median",
)


def run_ablation(
    grid: SweepGrid | None = FULL_GRID,
    variants: Sequence[Variant] = VARIANTS,
    jobs: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, dict[str, ControllerRun]], list[dict[str, Any]]]:
    """``(table rows, case runs, sweep rows)``; ``grid=None`` skips the sweep."""
    runs = run_cases(variants, progress=progress)
    sweep: list[dict[str, Any]] = []
    if grid is not None:
        if progress:
            progress(f"sweep: {len(variants)} variants × {grid.runs_per_variant} runs")
        sweep = run_sweep_grid(grid, variants, jobs=jobs)
    rows = []
    for v in variants:
        row: dict[str, Any] = {
            "variant": v.name,
            "controller": v.controller,
            "mu0": v.mu0,
            "surface": v.surface,
            "mapping": "yes" if v.mapping else "no",
        }
        for i, case in enumerate(CASES, start=1):
            cm = case_metrics(runs[case][v.name])
            row.update({f"case{i}_{k}": cm[k] for k in (*CASE_FIELDS, "max_abs_G", "max_abs_L")})
        row.update(_sweep_summary(sweep, v.name) if sweep else dict.fromkeys(ROW_FIELDS[-5:]))
        rows.append(row)
    return rows, runs, sweep


def _cell(v: Any) -> str:
    if v is None:
        return ""
    return repr(float(v)) if isinstance(v, float | np.floating) else str(v)


def ablation_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """Deterministic CSV: floats by ``repr``, empty for none."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(ROW_FIELDS)
    for r in rows:
        w.writerow([_cell(r.get(f)) for f in ROW_FIELDS])
    return buf.getvalue()


def sweep_csv(sweep: Sequence[Mapping[str, Any]]) -> str:
    """Success rate and settling median per variant and Δ (codesign.sweep.report's cells)."""
    from codesign.sweep.report import robustness_table, table_csv

    runs = [{"controller": r["variant"], "set": {}, "disturbance_scale": 1.0, **r} for r in sweep]
    return table_csv(robustness_table(runs))


def _md(v: Any, fmt: str = "{:.4g}") -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return fmt.format(v)
    return str(v)


def ablation_md(rows: Sequence[Mapping[str, Any]], grid: SweepGrid | None) -> str:
    """The table of the README and docs/ablation.md."""
    sweep_head = (
        f"sweep: Δ ∈ [{grid.delta[0]:g}, {grid.delta[1]:g}] ({grid.delta[2]} values) × {grid.x0_samples} random "
        f"x(0), {grid.study}"
        if grid
        else "no sweep"
    )
    out = [
        "| variant | μ0 | surface | mapping | case 1 settling | case 1 IAE | case 1 steady TV(u) | case 1 recovery "
        "| case 2 settling | case 2 IAE | case 2 recovery | max abs G | max abs L | sweep success | "
        "success, abs Δ ≤ 1 | sweep median settling |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:

        def st(i: int, r: Mapping[str, Any] = r) -> str:
            s = r[f"case{i}_settling_step"]
            return ("never" if s is None else str(s)) + ("" if r[f"case{i}_status"] == "ok" else " (diverged)")

        rec = [_md(r[f"case{i}_recovery_steps"]) for i in (1, 2)]
        gmax = max(r["case1_max_abs_G"], r["case2_max_abs_G"])
        lmax = max(r["case1_max_abs_L"], r["case2_max_abs_L"])
        out.append(
            f"| {r['variant']} | {r['mu0']} | {r['surface']} | {r['mapping']} | {st(1)} "
            f"| {_md(r['case1_iae'], '{:.1f}')} "
            f"| {_md(r['case1_steady_chattering'], '{:.3g}')} | {rec[0]} | {st(2)} | {_md(r['case2_iae'], '{:.1f}')} "
            f"| {rec[1]} | {gmax:.3g} | {lmax:.3g} | {_md(r['sweep_success'], '{:.0%}')} "
            f"| {_md(r['sweep_success_unit'], '{:.0%}')} | {_md(r['sweep_settling_median'], '{:g}')} |"
        )
    notes = [
        "",
        f"Settling: first k after which ‖x‖ ≤ 0.05 until the disturbance (k = 50); recovery: steps after "
        f"the window ends (k = 95) until ‖x‖ ≤ 0.05 for good; steady TV(u): Σ|u(k) − u(k−1)| over the last "
        f"{STEADY_STEPS} steps; max abs G / L over both cases, the surfaces and mapping coefficients the law "
        f"used. Success: status ok and settled before the disturbance ({sweep_head}).",
    ]
    return "\n".join(out + notes) + "\n"


def _present(runs: Mapping[str, Mapping[str, ControllerRun]]) -> list[Variant]:
    return [v for v in VARIANTS if v.name in runs[CASES[0]]]


def plot_ablation(
    runs: Mapping[str, Mapping[str, ControllerRun]],
    sweep: Sequence[Mapping[str, Any]],
    path: Path,
) -> None:
    """‖x(k)‖ in both cases (log scale) and the sweep's success rate against Δ, for the
    variants in ``runs``."""
    from codesign.figures import DPI, plt, shade_windows
    from codesign.styles import KIND_STYLE

    variants = _present(runs)

    ncols = 3 if sweep else 2
    fig, axes = plt.subplots(1, ncols, figsize=(5.0 * ncols, 4.2))

    def style(i: int, v: Variant) -> dict[str, Any]:
        # IMSMC wide and pale underneath: the variants equal to it are drawn on top of it
        if v.name == "imsmc":
            return {"color": KIND_STYLE["imsmc"]["color"], "lw": 5.0, "alpha": 0.35, "ls": "-"}
        return {"color": f"C{i}" if i != 3 else "k", "lw": 1.2, "ls": ["-", "--", "-.", ":"][i % 4]}

    for ax, case in zip(axes, CASES, strict=False):
        first = next(iter(runs[case].values()))
        study = load_study(case, warn=False)
        shade_windows(ax, study.plant.disturbance)
        for i, v in enumerate(variants):
            n = np.linalg.norm(runs[case][v.name].trajectory.x, axis=1)
            ax.semilogy(np.arange(n.size), n, label=v.name, **style(i, v))
        ax.axhline(0.05, color="0.4", lw=0.8, ls=":")
        ax.set_ylim(1e-4, 1e3)
        ax.set_xlim(0, first.trajectory.x.shape[0] - 1)
        ax.set_xlabel("$k$")
        ax.set_ylabel(r"$\|x(k)\|$")
        ax.set_title(f"{case}: Δ = {study.plant.delta.item():g}", fontsize=10)
        ax.grid(alpha=0.3, which="both")
    if sweep:
        ax = axes[-1]
        ax.axvspan(-1, 1, color="0.9")
        for i, v in enumerate(variants):
            mine = [r for r in sweep if r["variant"] == v.name]
            ds = sorted({r["delta"] for r in mine})
            rate = [
                np.mean([r["status"] == "ok" and r["settling_step"] is not None for r in mine if r["delta"] == d])
                for d in ds
            ]
            ax.plot(ds, rate, marker=".", label=v.name, **style(i, v))
        ax.set_xlabel("Δ")
        ax.set_ylabel("success rate (ok and settled)")
        ax.set_ylim(-0.03, 1.03)
        ax.set_title("Sweep over Δ × x(0)", fontsize=10)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, frameon=False, fontsize=8)
    fig.suptitle("Ablation: which IMSMC ingredient gives the speed-up")
    fig.tight_layout(rect=(0, 0.1, 1, 0.96))
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    plt.close(fig)


def write_ablation(
    out: Path,
    rows: Sequence[Mapping[str, Any]],
    runs: Mapping[str, Mapping[str, ControllerRun]],
    sweep: Sequence[Mapping[str, Any]],
    grid: SweepGrid | None,
    force: bool = False,
    extra_provenance: Mapping[str, Any] | None = None,
) -> None:
    """``ablation.csv``, ``ablation_sweep.csv``, ``ablation.md``, ``ablation.png``,
    ``provenance.json``: one folder, replaced in one rename."""
    from codesign.results import atomic_dir, provenance, write_json

    with atomic_dir(out, force=force) as tmp:
        (tmp / "ablation.csv").write_text(ablation_csv(rows), encoding="utf-8", newline="\n")
        if sweep:
            (tmp / "ablation_sweep.csv").write_text(sweep_csv(sweep), encoding="utf-8", newline="\n")
        (tmp / "ablation.md").write_text("# Ablation of IMSMC\n\n" + ablation_md(rows, grid), encoding="utf-8")
        plot_ablation(runs, sweep, tmp / "ablation.png")
        grid_d = None if grid is None else {**grid.__dict__, "overrides": list(grid.overrides)}
        write_json(
            tmp / "provenance.json",
            provenance(
                grid.seed if grid else None,
                {
                    "variants": [
                        {"name": v.name, "controller": v.controller, "set": dict(v.sets), "note": v.note}
                        for v in _present(runs)
                    ],
                    "grid": grid_d,
                    **(extra_provenance or {}),
                },
            ),
        )
