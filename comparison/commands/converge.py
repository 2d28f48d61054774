"""``cohesion-study converge JOBDIR [--levels 2|3] [--out DIR]``."""

from __future__ import annotations

import argparse
from pathlib import Path

from comparison.commands.common import DEFAULT_TIMEOUT


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``converge`` subcommand."""
    p = sub.add_parser(
        "converge",
        help="rerun a job at dt/2 (and dt/4) and report the change of every metric",
        description="Prepare and run the job with the timestep halved (--levels 3: also "
        "quartered), then write DIR/converge.json and DIR/converge.csv (default DIR: "
        "<campaign>/_converge/<job_id>) and print the table. Exit 0 when every metric is "
        "dt-converged, 1 when not.",
    )
    p.add_argument("jobdir", type=Path, help="a prepared (or finished) job directory")
    p.add_argument("--levels", type=int, choices=[2, 3], default=2,
                   help="2: dt and dt/2 (default); 3: also dt/4")
    p.add_argument("--out", type=Path, help="where the levels and the table go")
    p.add_argument("--threads", type=int, default=1, help="threads per job (YADE)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="seconds per job")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from comparison.backends import RunOptions
    from comparison.diagnostics.converge import converge, render

    record = converge(args.jobdir, args.levels, args.out,
                      RunOptions(timeout=args.timeout, threads=args.threads))
    print(render(record))
    return 0 if record["converged"] else 1
