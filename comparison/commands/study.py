"""``validate``, ``plan`` and ``prepare``: a study file, its jobs, their inputs."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from comparison.errors import InputError

PLAN_COLUMNS = [
    ("job_id", "{}"), ("setup", "{}"), ("psd", "{}"), ("law", "{}"), ("simulator", "{}"),
    ("seed", "{}"), ("timestep", "{:.4g}"), ("rayleigh_percent", "{:.1f}"),
    ("tolerance", "{:.0e}"), ("n_facets", "{}"), ("punch_speed", "{:g}"),
    ("n_particles", "{}"), ("simulated_time", "{:.4g}"), ("n_steps", "{}"),
]


#: Help of every STUDY positional.
STUDY_HELP = "study YAML file (keys: docs/study-file.md), e.g. configs/demo.yaml"
#: Filter options: (option, Job attribute, type, what it selects).
FILTERS = (("setup", int, "setup id"), ("psd", str, "PSD name"), ("law", str, "cohesion law"),
           ("simulator", str, "simulator"), ("seed", int, "seed"))


def _filters(p: argparse.ArgumentParser) -> None:
    for name, kind, what in FILTERS:
        p.add_argument(f"--{name}", type=kind, action="append", metavar=name.upper(),
                       help=f"only this {what} (repeatable; default: every {what} of the study)")


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register ``validate``, ``plan`` and ``prepare``."""
    from comparison.cli import HelpFormatter

    p = sub.add_parser("validate", help="check a study file; exit 0 if valid, 2 if not",
                       formatter_class=HelpFormatter)
    p.add_argument("study", type=Path, help=STUDY_HELP)
    p.set_defaults(func=_validate)

    p = sub.add_parser("plan", help="list the jobs of a study, one row per job",
                       formatter_class=HelpFormatter,
                       description="List the selected jobs. With --cost, their expected CPU "
                       "time instead (steps × particles × a rate per simulator and law, "
                       "comparison/cost.py), totals per simulator and per setup, the wall "
                       "time on --jobs workers run longest first (as `run` does) and the "
                       "cores that make it a one-day run.")
    p.add_argument("study", type=Path, help=STUDY_HELP)
    p.add_argument("--json", action="store_true", help="print a JSON list of objects "
                   "(with --cost: one object with rates, jobs and totals)")
    p.add_argument("--cost", action="store_true",
                   help="print each job's expected CPU time and the totals")
    p.add_argument("--calibrate", type=Path, action="append", metavar="DIR",
                   help="with --cost: take the rates from the finished jobs of this campaign "
                   "directory (the --out of run; repeatable, pooled) where it has them "
                   "(default: the measured table in comparison/cost.py)")
    p.add_argument("--jobs", type=int, metavar="N",
                   help="with --cost: workers of the wall-time estimate (default: 1)")
    _filters(p)
    p.set_defaults(func=_plan)

    p = sub.add_parser("prepare", help="write each job's inputs into DIR/<job_id>/",
                       formatter_class=HelpFormatter)
    p.add_argument("study", type=Path, help=STUDY_HELP)
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="output directory (one sub-directory per job)")
    _filters(p)
    p.set_defaults(func=_prepare)


def _check_filters(study: Any, args: argparse.Namespace) -> None:
    """Every filter value must exist in the study; InputError naming the allowed ones."""
    allowed = {"setup": [s.id for s in study.setups], "psd": list(study.psds),
               "law": list(study.laws), "simulator": list(study.simulators),
               "seed": list(study.seeds)}
    for name, _kind, _what in FILTERS:
        for value in getattr(args, name, None) or []:
            if value not in allowed[name]:
                raise InputError(
                    f"{name} {value!r} is not in the study; allowed: "
                    + ", ".join(str(v) for v in allowed[name]),
                    file=str(args.study), fix=f"pick --{name} from that list")


def load_jobs(args: argparse.Namespace) -> tuple[Any, list[Any]]:
    """The study and its jobs selected by the filter options.

    Commands that write (``--out``) pack every bed first, so a study whose
    particles do not fit fails before anything is written. A filter value the
    study does not have is an InputError naming the allowed values.
    """
    from comparison.jobs import expand, select
    from comparison.study import check_packings, load_study

    study = load_study(args.study)
    _check_filters(study, args)
    if getattr(args, "out", None) is not None:
        check_packings(study)
    jobs = select(expand(study), setup=args.setup, psd=args.psd, law=args.law,
                  simulator=args.simulator, seed=args.seed)
    if not jobs:
        raise InputError("the filters select no job", file=str(args.study),
                         fix="check --setup/--psd/--law/--simulator/--seed against the study")
    return study, jobs


def _validate(args: argparse.Namespace) -> int:
    from comparison.jobs import expand
    from comparison.study import check_packings, load_study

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


def print_table(header: list[str], table: list[list[str]]) -> None:
    """Columns padded to their widest cell, two spaces apart (``plan``'s format)."""
    widths = [max(len(h), *(len(t[i]) for t in table)) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    for t in table:
        print("  ".join(c.ljust(w) for c, w in zip(t, widths, strict=True)))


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
