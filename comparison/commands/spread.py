"""``cohesion-study spread JOBDIR [--runs N] [--against OTHER] [--out DIR]``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``spread`` subcommand."""
    from comparison.targets import bulk_text

    p = sub.add_parser(
        "spread",
        help="rerun a job with its bed moved by a picometre: its metrics' own spread",
        description="Rerun a finished job N times from its settled bed with one particle "
        "moved by 1e-12 m (a different one each run) and write each metric's values, mean "
        "and standard deviation to DIR/spread.json and DIR/spread.csv (see "
        "comparison/diagnostics/spread.py); with --against, compare another job of the "
        f"same bed (the other simulator, another law) with that ensemble: {bulk_text()} of "
        "the mean. Exit 0 when every run finished (and the other job is within the targets), "
        "1 when not, 2 on bad input.",
    )
    p.add_argument("jobdir", type=Path, help="a job directory whose bed was settled apart "
                   "(creation: shared, or settling_cohesion: false)")
    p.add_argument("--runs", type=int, default=5, help="perturbed runs (default 5)")
    p.add_argument("--against", type=Path, default=None, metavar="OTHER",
                   help="a finished job of the same bed to compare with the ensemble")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where the runs go (default: <campaign>/_spread/<job_id>/)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from comparison.diagnostics.spread import SPREAD_JSON, Options, describe, run

    report = run(args.jobdir, Options(runs=args.runs, against=args.against, out=args.out))
    print(f"{Path(report['_dir']) / SPREAD_JSON}: {describe(report)}")
    return 0 if report["passed"] else 1
