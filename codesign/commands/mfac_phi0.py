"""``codesign mfac-phi0 [STUDY]``: sweep the data-driven SMC's initial PPD estimate ``φ̂(0)``.

The paper (Example 2) states that with its parameters the output diverges "until" ``φ̂(0)``
reaches 40. This command measures that claim for the reconstruction in
:mod:`codesign.controllers.mfac`: one closed-loop run per ``φ̂(0)``, and a table
(``phi0_sweep.csv``, ``phi0_sweep.md``) and figure (``phi0_sweep.png``) of the final and
peak ``|y|``, whether the run diverged (the simulator's ``‖x‖`` threshold, a non-finite
state, or a final ``|y|`` above ``GROWTH · max(|y(0)|, 1)``) and the settling step of ``|y|``.
"""

from __future__ import annotations

import argparse
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from codesign.commands.common import add_study_arguments, progress
from codesign.errors import ConfigError

NAME = "mfac-phi0"
HELP = (
    "sweep φ̂(0) of the data-driven SMC (mfac) on Example 2: final |y|, divergence, table and figure"
)

GROWTH = 10.0

COLUMNS = (
    "reading",
    "phi0",
    "status",
    "diverged",
    "final_abs_y",
    "max_abs_y",
    "settling_step",
    "stop_step",
    "phi_resets",
)


def parse_range(text: str) -> list[float]:
    """``START:STOP:COUNT`` (evenly spaced, both ends included) or a comma-separated list."""
    try:
        if ":" in text:
            start, stop, count = text.split(":")
            n = int(count)
            if n < 1:
                raise ValueError
            return [float(v) for v in np.linspace(float(start), float(stop), n)]
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(
            "--phi0", f"expected START:STOP:COUNT or a comma list of numbers, got {text!r}"
        ) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_study_arguments(p, study_required=False)
    p.set_defaults(study="example2")
    p.add_argument(
        "--phi0",
        default="1:60:60",
        help="values of φ̂(0): START:STOP:COUNT or a list (default 1:60:60)",
    )
    p.add_argument(
        "--readings",
        default="all",
        help="comma-separated mfac readings to sweep, or 'all' (default; codesign controllers mfac)",
    )
    p.add_argument("--out", type=Path, help="output folder (default: runs/<study>-phi0)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing folder that is not a codesign output",
    )


def parse_readings(text: str) -> list[str]:
    """``all`` or a comma list of :data:`codesign.controllers.mfac.READINGS`."""
    from codesign.controllers.mfac import READINGS

    names = list(READINGS) if text.strip() == "all" else [r.strip() for r in text.split(",") if r.strip()]
    bad = [r for r in names if r not in READINGS]
    if bad or not names:
        raise ConfigError("--readings", f"expected 'all' or some of {', '.join(READINGS)}, got {text!r}")
    return names


def sweep(
    study_spec: str, overrides: Sequence[str], values: Sequence[float], reading: str | None = None
) -> list[dict[str, Any]]:
    """One ``mfac`` run per ``φ̂(0)`` under ``reading`` (``None``: the study's, else the
    default); settling of ``|y|`` with the study's ``metrics.tol``."""
    from codesign.metrics import settled_from
    from codesign.runner import run_controller
    from codesign.study import load_study

    rows = []
    for phi0 in values:
        if phi0 == 0:
            raise ConfigError("--phi0", "φ̂(0) = 0 is not allowed (the reset rule needs its sign)")
        pinned = [] if reading is None else [f'mfac.reading="{reading}"']
        study = load_study(
            study_spec,
            [*overrides, 'controllers=["mfac"]', f"mfac.phi0={float(phi0)!r}", *pinned],
            warn=False,
        )
        if study.output is None:
            raise ConfigError(
                "output", f"study {study.name!r} has no output matrix; mfac needs y = C x"
            )
        run = run_controller(study, "mfac")
        y = np.abs(run.trajectory.x @ study.output.T)[:, 0]
        starts = [w.start for w in study.plant.disturbance]
        # the simulator's ‖x‖ threshold, or an output that ends ten times above where it began
        diverged = run.trajectory.status == "diverged" or not y[-1] <= GROWTH * max(y[0], 1.0)
        rows.append(
            {
                "reading": study.controller_params["mfac"].get("reading", "default"),
                "phi0": float(phi0),
                "status": run.trajectory.status,
                "diverged": "yes" if diverged else "no",
                "final_abs_y": float(y[-1]),
                "max_abs_y": float(y.max()),
                "settling_step": settled_from(y, 0, min(starts, default=len(y)), study.metrics.tol),
                "stop_step": run.trajectory.stop_step,
                "phi_resets": run.metrics.get("phi_resets"),
            }
        )
    return rows


def _cell(v: Any) -> str:
    if v is None:
        return ""
    return repr(v) if isinstance(v, float) else str(v)


def table_csv(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    buf.write(",".join(COLUMNS) + "\n")
    for r in rows:
        buf.write(",".join(_cell(r[c]) for c in COLUMNS) + "\n")
    return buf.getvalue()


def table_md(rows: Sequence[dict[str, Any]], title: str) -> str:
    n_div = sum(r["diverged"] == "yes" for r in rows)
    lines = [
        f"# {title}",
        "",
        f"{len(rows)} runs, {n_div} diverged.",
        "",
    ]
    for reading in dict.fromkeys(r["reading"] for r in rows):
        of = [r for r in rows if r["reading"] == reading]
        div = [f"{r['phi0']:g}" for r in of if r["diverged"] == "yes"]
        lines.append(f"- reading `{reading}`: {len(div)} of {len(of)} diverged ({', '.join(div) or 'none'})")
    lines += [
        "",
        "| reading | φ̂(0) | diverged | final abs y | max abs y | settling step | stop step | PPD resets |",
        "| :--- | ---: | :---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['reading']} | {r['phi0']:g} | {r['diverged']} | {r['final_abs_y']:.4g} | {r['max_abs_y']:.4g} | "
            f"{_cell(r['settling_step'])} | {_cell(r['stop_step'])} | {_cell(r['phi_resets'])} |"
        )
    return "\n".join(lines) + "\n"


def plot_sweep(rows: Sequence[dict[str, Any]], path: Path, title: str) -> None:
    from codesign.figures import DPI, plt

    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    for j, reading in enumerate(dict.fromkeys(r["reading"] for r in rows)):
        of = [r for r in rows if r["reading"] == reading]
        phi = np.array([r["phi0"] for r in of])
        ax.semilogy(phi, [r["final_abs_y"] for r in of], "o-", ms=3, color=f"C{j}", label=f"{reading}: final |y|")
        ax.semilogy(phi, [r["max_abs_y"] for r in of], "s--", ms=3, color=f"C{j}", alpha=0.6,
                    label=f"{reading}: max |y|")
        div = [r["phi0"] for r in of if r["diverged"] == "yes"]
        ax.plot(div, [1e-6] * len(div), "x", color=f"C{j}", label=f"{reading}: diverged")
    ax.axvline(40, color="0.5", ls=":", label="paper: φ̂(0) = 40")
    ax.set_xlabel(r"$\hat\phi(0)$")
    ax.set_ylabel("|y|")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    from codesign.results import atomic_dir, check_out, provenance, write_json, write_text_atomic

    values = parse_range(args.phi0)
    readings = parse_readings(args.readings)
    if not values:
        raise ConfigError("--phi0", "expected at least one value")
    out = args.out or Path("runs") / f"{Path(str(args.study)).stem}-phi0"
    check_out(out, force=args.force)  # before the runs
    progress(f"[{args.study}] mfac ({', '.join(readings)}) for {len(values)} values of φ̂(0) …")
    rows = [row for reading in readings for row in sweep(args.study, args.overrides, values, reading)]
    title = f"{args.study}: data-driven SMC (mfac) against φ̂(0)"
    with atomic_dir(out, force=args.force) as tmp:
        write_text_atomic(tmp / "phi0_sweep.csv", table_csv(rows))
        write_text_atomic(tmp / "phi0_sweep.md", table_md(rows, title))
        plot_sweep(rows, tmp / "phi0_sweep.png", title)
        write_json(
            tmp / "provenance.json",
            provenance(None, {"phi0": values, "readings": readings, "overrides": list(args.overrides)}),
        )
    n_div = sum(r["diverged"] == "yes" for r in rows)
    progress(f"  {n_div} of {len(rows)} runs diverged; wrote {out}")
    return 0
