"""``cohesion-study contact SCENARIO [SCENARIO ...] --simulator yade|liggghts --out DIR``."""

from __future__ import annotations

import argparse
import sys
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
        "contact otherwise than LIGGGHTS (meta.json: differences). Several scenarios go "
        "to DIR/<file stem>/ each, YADE's all in one process. Exit 2 on a bad scenario "
        "(before any runs), 1 when a simulation fails (the others are run and written).",
    )
    p.add_argument("scenario", type=Path, nargs="+",
                   help="scenario YAML file(s) (keys: docs/how-to/contact-scenarios.md)")
    p.add_argument("--simulator", required=True, choices=["yade", "liggghts"],
                   help="which simulator runs it")
    p.add_argument("--out", required=True, type=Path, metavar="DIR",
                   help="output directory (created)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from comparison.commands.common import EXIT_FAILED, EXIT_OK
    from comparison.config.errors import InputError, SimulationFailed
    from comparison.contact import physics
    from comparison.contact.runner import run_contacts
    from comparison.contact.scenario import load_scenario

    paths: list[Path] = args.scenario
    if len(paths) == 1:
        outs = [args.out]
    else:
        stems = [p.stem for p in paths]
        twice = sorted({s for s in stems if stems.count(s) > 1})
        if twice:
            raise InputError(f"scenario files with the same name {', '.join(twice)!s}: "
                             f"their outputs would share {args.out}/<name>/",
                             fix="rename one, or run them in two calls with their own --out")
        outs = [args.out / stem for stem in stems]
    scenarios = [load_scenario(p) for p in paths]  # every file checked before any runs
    runs = run_contacts(list(zip(paths, outs, strict=True)), args.simulator)
    failed = [(p, r) for p, r in zip(paths, runs, strict=True) if isinstance(r, Exception)]
    if len(paths) == 1 and failed:
        raise failed[0][1]
    # the report: the terms a switch makes YADE compute otherwise than LIGGGHTS
    for path, scenario, run in zip(paths, scenarios, runs, strict=True):
        if isinstance(run, SimulationFailed):
            print(f"cohesion-study: error: {path}: {run.line()}", file=sys.stderr)
            continue
        if len(paths) > 1:
            print(f"{path}: {run}")
        for difference in physics.differences(scenario):
            print(difference.line())
        for note in physics.not_applicable(scenario):
            print(note)
    return EXIT_FAILED if failed else EXIT_OK

