"""``cohesion-study contact SCENARIO --simulator yade|liggghts --out DIR``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``contact`` subcommand."""
    from comparison.commands.common import HelpFormatter

    p = sub.add_parser(
        "contact",
        help="run a two-body contact scenario in one simulator",
        formatter_class=HelpFormatter,
        description="Run a two-body contact scenario (see configs/contact/) and write "
        "DIR/contact.csv and DIR/meta.json; the simulator's input and log go to "
        "DIR/work-SIMULATOR/; prints each term in which a switch makes YADE compute the "
        "contact otherwise than LIGGGHTS (meta.json: differences). Exit 2 on a bad "
        "scenario, 1 when the simulation fails.",
    )
    p.add_argument("scenario", type=Path,
                   help="scenario YAML file (keys: docs/how-to/contact-scenarios.md)")
    p.add_argument("--simulator", required=True, choices=["yade", "liggghts"],
                   help="which simulator runs it")
    p.add_argument("--out", required=True, type=Path, metavar="DIR",
                   help="output directory (created)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from comparison.contact import physics
    from comparison.contact.runner import run_contact
    from comparison.contact.scenario import load_scenario

    run_contact(args.scenario, args.simulator, args.out)
    # the report: the terms a switch makes YADE compute otherwise than LIGGGHTS
    scenario = load_scenario(args.scenario)
    for difference in physics.differences(scenario):
        print(difference.line())
    for note in physics.not_applicable(scenario):
        print(note)
    return 0
