"""``codesign bench``: the solver benchmark table (per-step solve, closed loop, Monte Carlo,
scaling) and the problem suite (codesign.bench_suite), with ratios measured in the same run."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from codesign.commands.common import progress

NAME = "bench"
HELP = "benchmark the per-step solvers on a problem suite, the closed loop and the Monte Carlo"


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true",
                   help="fewer samples, 1,000 Monte Carlo runs, fewer sizes (< 60 s)")
    p.add_argument("--json", type=Path, metavar="FILE", help="also write every number to FILE")
    p.add_argument("--iters", type=int, default=2,
                   help="fixed Gauss-Newton iterations of the compiled path (default 2)")
    p.add_argument("--study", default="example1-case1,example1-case2",
                   help="comma-separated built-in studies whose closed loops give suite points")
    p.add_argument("--formulation", default="paper,regularized,certified",
                   help="comma-separated formulations of the suite (any registered one)")
    p.add_argument("--init", default="zero,warm", help="starts of the suite: zero, warm")
    p.add_argument("--solvers", default="ipopt,sqpmethod,gauss-newton,lm,compiled",
                   help="comma-separated solvers of the suite (registered ones and 'compiled')")
    p.add_argument("--samples", type=int, default=4,
                   help="closed-loop samples per formulation x start x sub-problem (1..100)")
    p.add_argument("--suite-only", action="store_true", help="only the problem suite")


def _check(args: argparse.Namespace) -> dict:
    from codesign.errors import ConfigError, SolverError
    from codesign.formulation import formulation_spec
    from codesign.solvers import solver_plugin
    from codesign.study import load_study

    if args.iters < 1:
        raise ConfigError("--iters", f"expected an integer >= 1, got {args.iters}")
    if not 1 <= args.samples <= 100:
        raise ConfigError("--samples", f"expected an integer in 1..100, got {args.samples}")
    inits = _names(args.init)
    if not inits or any(i not in ("zero", "warm") for i in inits):
        raise ConfigError("--init", f"expected zero and/or warm, got {args.init!r}")
    forms, solvers, studies = _names(args.formulation), _names(args.solvers), _names(args.study)
    for opt, vals in (("--formulation", forms), ("--solvers", solvers), ("--study", studies)):
        if not vals:
            raise ConfigError(opt, "expected a comma-separated list of names")
    for f in forms:
        formulation_spec(f, field="--formulation")
    for s in solvers:
        try:
            if s != "compiled":
                solver_plugin(s)
        except SolverError:
            raise ConfigError("--solvers", f"unknown solver {s!r}") from None
    for s in studies:
        try:
            load_study(s, warn=False)
        except ConfigError as exc:
            raise ConfigError("--study", exc.expected) from None
    return {"study_names": studies, "formulations": forms, "inits": inits, "solvers": solvers,
            "samples": args.samples}


def main(args: argparse.Namespace) -> int:
    from codesign.bench import BenchReport, format_table, run_bench
    from codesign.bench_suite import run_suite, suite_table
    from codesign.paths import check_target
    from codesign.results import provenance, write_json

    suite_args = _check(args)
    if args.json is not None:
        check_target(args.json, "--json", folder=False)  # before the benchmark, not after it
    progress("benchmarking the problem suite…")
    suite = run_suite(**suite_args, repeat=1 if args.quick else 3)
    if args.suite_only:
        report = BenchReport(suite, {}, {}, provenance(), args.quick)
    else:
        progress("benchmarking (quick)…" if args.quick else "benchmarking…")
        report = run_bench(quick=args.quick, iters=args.iters)
        print(format_table(report))
        report.rows = report.rows + suite
    print(suite_table(suite))
    if args.json:
        write_json(args.json, report.as_dict())
        progress(f"wrote {args.json}")
    json.dumps(report.as_dict(), allow_nan=True)  # fail here, not later, on a non-JSON value
    return 0
