"""``cohesion-study contact SCENARIO --simulator yade|liggghts --out DIR``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``contact`` subcommand."""
    p = sub.add_parser(
        "contact",
        help="run a two-body contact scenario in one simulator",
        description="Run a two-body contact scenario (see configs/contact/) and write "
        "DIR/contact.csv and DIR/meta.json.",
    )
    p.add_argument("scenario", type=Path, help="scenario YAML file")
    p.add_argument("--simulator", required=True, choices=["yade", "liggghts"])
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from comparison.contact.runner import run_contact

    run_contact(args.scenario, args.simulator, args.out)
    return 0
