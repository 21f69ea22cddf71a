"""``codesign claims``: test each claim of the paper against a criterion stated in advance and
write the ledger (``claims.md``; ``claims.json`` with ``--json``)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from codesign.commands.common import progress

NAME = "claims"
HELP = "test the paper's claims one by one: verdict, evidence and re-check command per claim (claims.md/json)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("runs") / "claims", help="output folder (default: runs/claims)")
    p.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="also write the ledger as a JSON list to FILE (no FILE: print it on stdout)",
    )
    p.add_argument("--only", help="comma-separated claim ids to check, e.g. C2,C11 (default: all)")
    p.add_argument("--force", action="store_true", help="replace an existing folder that is not a codesign output")


def main(args: argparse.Namespace) -> int:
    from codesign.paper.claims import evaluate, ledger_json, ledger_markdown, write_ledger
    from codesign.results import atomic_dir, provenance, write_json, write_text_atomic

    only = [c.strip() for c in args.only.split(",") if c.strip()] if args.only else None
    t0 = time.perf_counter()
    entries = evaluate(only, progress=progress)
    wall = time.perf_counter() - t0
    with atomic_dir(args.out, force=args.force) as tmp:
        write_ledger(tmp, entries)
        write_json(tmp / "provenance.json", provenance(None, {"only": only, "run_time_s": round(wall, 3)}))
    if args.json == "-":
        sys.stdout.write(ledger_json(entries))
    else:
        if args.json:
            write_text_atomic(Path(args.json), ledger_json(entries))
        print(ledger_markdown(entries), end="")
    for e in entries:
        progress(f"  {e.id:4s} {e.verdict}")
    progress(f"wrote {args.out} ({wall:.1f} s)")
    return 0
