"""``codesign bench``: the solver benchmark table (per-step solve, closed loop, Monte Carlo,
scaling), with the ratio to IPOPT measured in the same run and the machine's versions."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from codesign.commands.common import progress

NAME = "bench"
HELP = "benchmark the per-step solvers, the closed loop and the compiled Monte Carlo"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true",
                   help="fewer samples, 1,000 Monte Carlo runs, fewer sizes (< 60 s)")
    p.add_argument("--json", type=Path, metavar="FILE", help="also write every number to FILE")
    p.add_argument("--iters", type=int, default=2,
                   help="fixed Gauss-Newton iterations of the compiled path (default 2)")


def main(args: argparse.Namespace) -> int:
    from codesign.bench import format_table, run_bench
    from codesign.errors import ConfigError
    from codesign.paths import check_target
    from codesign.results import write_json

    if args.iters < 1:
        raise ConfigError("--iters", f"expected an integer >= 1, got {args.iters}")
    if args.json is not None:
        check_target(args.json, "--json", folder=False)  # before the benchmark, not after it
    progress("benchmarking (quick)…" if args.quick else "benchmarking…")
    report = run_bench(quick=args.quick, iters=args.iters)
    print(format_table(report))
    if args.json:
        write_json(args.json, report.as_dict())
        progress(f"wrote {args.json}")
    json.dumps(report.as_dict(), allow_nan=True)  # fail here, not later, on a non-JSON value
    return 0
