"""``validate``, ``plan`` and ``prepare``: a study file, its jobs, their inputs."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from comparison.commands.common import STUDY_HELP, add_filters, load_jobs, print_table
from comparison.config.errors import InputError

PLAN_COLUMNS = [
    ("job_id", "{}"), ("setup", "{}"), ("psd", "{}"), ("law", "{}"), ("simulator", "{}"),
    ("seed", "{}"), ("timestep", "{:.4g}"), ("rayleigh_percent", "{:.1f}"),
    ("tolerance", "{:.0e}"), ("n_facets", "{}"), ("punch_speed", "{:g}"),
    ("n_particles", "{}"), ("simulated_time", "{:.4g}"), ("n_steps", "{}"),
]


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register ``validate``, ``plan`` and ``prepare``."""
    from comparison.commands.common import HelpFormatter

    p = sub.add_parser("validate", help="check a study file; exit 0 if valid, 2 if not",
                       formatter_class=HelpFormatter)
    p.add_argument("study", type=Path, help=STUDY_HELP)
    p.set_defaults(func=_validate)

    p = sub.add_parser("plan", help="list the jobs of a study, one row per job",
                       formatter_class=HelpFormatter,
                       description="List the selected jobs. With --cost, their expected CPU "
                       "time instead (steps × particles × a rate per simulator and law, "
                       "comparison/campaigns/cost.py), totals per simulator and per setup, the "
                       "wall time on --jobs workers run longest first (as `run` does) and the "
                       "cores that make it a one-day run.")
    p.add_argument("study", type=Path, help=STUDY_HELP)
    p.add_argument("--json", action="store_true", help="print a JSON list of objects "
                   "(with --cost: one object with rates, jobs and totals)")
    p.add_argument("--cost", action="store_true",
                   help="print each job's expected CPU time and the totals")
    p.add_argument("--calibrate", type=Path, action="append", metavar="DIR",
                   help="with --cost: take the rates from the finished jobs of this campaign "
                   "directory (the --out of run; repeatable, pooled) where it has them "
                   "(default: the measured table in comparison/campaigns/cost.py)")
    p.add_argument("--jobs", type=int, metavar="N",
                   help="with --cost: workers of the wall-time estimate (default: 1)")
    add_filters(p)
    p.set_defaults(func=_plan)

    p = sub.add_parser("prepare", help="write each job's inputs into DIR/<job_id>/",
                       formatter_class=HelpFormatter)
    p.add_argument("study", type=Path, help=STUDY_HELP)
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="output directory (one sub-directory per job)")
    add_filters(p)
    p.set_defaults(func=_prepare)


def _validate(args: argparse.Namespace) -> int:
    from comparison.config.study import load_study
    from comparison.jobs import check_packings, expand

    study = load_study(args.study)
    check_packings(study)
    n = len(expand(study))
    total = (len(study.setups) * len(study.psds) * len(study.laws) * len(study.simulators)
             * len(study.seeds))
    rules = f", {n} of them selected by `include`" if study.include else ""
    print(f"{args.study}: valid — {len(study.setups)} setups × {len(study.psds)} PSDs × "
          f"{len(study.laws)} laws × {len(study.simulators)} simulators × "
          f"{len(study.seeds)} seeds = {total} jobs{rules}")
    return 0


def _plan(args: argparse.Namespace) -> int:
    from comparison.jobs import plan_row

    if not args.cost and (args.calibrate or args.jobs is not None):
        raise InputError("--calibrate and --jobs are only used with --cost",
                         fix="add --cost, or drop them")
    if args.cost:
        from comparison.commands.cost import plan_cost

        return plan_cost(args, load_jobs(args)[1])
    rows = [plan_row(j) for j in load_jobs(args)[1]]
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print_table([k for k, _ in PLAN_COLUMNS],
                [[fmt.format(r[k]) for k, fmt in PLAN_COLUMNS] for r in rows])
    print(f"# {len(rows)} jobs")
    return 0


def _prepare(args: argparse.Namespace) -> int:
    from comparison.jobs import prepare

    _study, jobs = load_jobs(args)
    written = kept = 0
    for _job, _directory, new in prepare(jobs, args.out):
        written += new
        kept += not new
    print(f"{args.out}: {written} job directories written, {kept} already prepared "
          f"({len(jobs)} jobs)")
    return 0
