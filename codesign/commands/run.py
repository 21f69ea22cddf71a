"""``codesign run STUDY``: simulate a study with its controllers and write the run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from codesign.commands.common import add_study_arguments, controller_list, progress
from codesign.study import apply_overrides, build_study, load_study_dict, refuse_option

NAME = "run"
HELP = "run a study (built-in name or TOML) and write CSVs, metrics.json, study.toml and a figure"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_study_arguments(p)
    p.add_argument("--controllers", help="comma-separated controllers (default: the study's list)")
    p.add_argument("--out", type=Path, help="output folder (default: runs/<study>)")
    p.add_argument("--no-plot", action="store_true", help="do not write the figure")
    p.add_argument("--force", action="store_true", help="replace an existing folder that is not a codesign output")


def main(args: argparse.Namespace) -> int:
    from codesign.results import atomic_dir, check_out, run_bytes, write_run
    from codesign.runner import run_study

    raw = load_study_dict(args.study)
    if "compare" in raw:  # a grid study (codesign.paper.compare), e.g. formulations-compare
        from codesign.paper.compare import run_compare

        refuse_option("--controllers", args.controllers, "a [compare] study runs its own grid of formulations")
        run_compare(raw, args.overrides, args.out, args.force, args.no_plot, progress=progress)
        return 0
    data = apply_overrides(raw, args.overrides)
    names = controller_list(args.controllers)
    if names is not None:
        data["controllers"] = names
    study = build_study(data)
    out = args.out or Path("runs") / study.name
    check_out(out, force=args.force, need=run_bytes(study))  # before the runs, and room for the files
    runs = run_study(study, progress=lambda n: progress(f"[{study.name}] running {n} …"))
    with atomic_dir(out, force=args.force) as tmp:
        write_run(tmp, study.raw, runs, output=study.output, seed=study.seed,
                  extra_provenance={"simulator": study.simulator.record()})
        if not args.no_plot:
            from codesign.figures import plot_panels  # matplotlib only when plotting

            panels = [f"x{i + 1}" for i in range(study.plant.nx)] + [f"u{i + 1}" for i in range(study.plant.nu)]
            panels += [f"s{i + 1}" for i in range(study.plant.nu)]
            if study.output is not None:
                panels = [f"y{i + 1}" for i in range(study.output.shape[0])] + panels
            plot_panels(runs, panels, study.plant.disturbance, tmp / f"{study.name}.png",
                        title=study.description or study.name, output=study.output)
    for name, run in runs.items():
        m = run.metrics
        progress(f"  {name:10s} status={m['status']} settling={m['settling_step']} iae={m['iae']:.3f} "
                 f"chattering={m['chattering']:.3f}")
    progress(f"wrote {out}")
    return 0
