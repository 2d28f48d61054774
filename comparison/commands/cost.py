"""``plan --cost``: the expected CPU time of a study's jobs (model: campaigns/cost.py)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from typing import Any

from comparison.campaigns import cost
from comparison.commands.common import DEFAULT_TIMEOUT, print_table
from comparison.config.errors import InputError

#: Columns of the job table: (header, the cell of an item).
COST_COLUMNS: tuple[tuple[str, Callable[[cost.Item], str]], ...] = (
    ("job_id", lambda it: it.job_id), ("setup", lambda it: str(it.setup)),
    ("psd", lambda it: it.psd), ("law", lambda it: it.law),
    ("simulator", lambda it: it.simulator), ("seed", lambda it: str(it.seed)),
    ("steps", lambda it: str(it.n_steps)), ("particles", lambda it: str(it.n_particles)),
    ("rate", lambda it: it.rate.label), ("expected_cpu_h", lambda it: _hours(it.seconds)),
)


def _hours(seconds: float) -> str:
    """Hours, three significant digits, never in exponent notation."""
    h = seconds / 3600
    return f"{h:,.0f}" if h >= 100 else f"{h:.3g}"


def plan_cost(args: argparse.Namespace, jobs: list[Any]) -> int:
    """Print the cost of ``jobs`` (a table, or JSON with ``--json``); returns 0."""
    workers = 1 if args.jobs is None else args.jobs
    if workers < 1:
        raise InputError(f"--jobs must be >= 1 (got {workers})")
    table = cost.rate_table(cost.calibrate(args.calibrate) if args.calibrate else None)
    items = cost.work_items(jobs, table)
    seconds = [it.seconds for it in items]
    total = sum(seconds)
    wall = cost.lpt_makespan(seconds, workers)
    cores = cost.cores_for(seconds)
    longest = max(items, key=lambda it: (it.seconds, it.job_id))
    over = [it for it in items if it.seconds > DEFAULT_TIMEOUT]
    fit = [s for s in seconds if s <= cost.DAY]  # the runs that can end within a day
    # the rates used, and every calibrated one (what DEFAULT_RATES is re-measured from)
    rates = sorted({it.rate for it in items} | set(table.calibrated.values()),
                   key=lambda r: (r.simulator, r.law is not None, r.law or ""))
    by_sim, by_setup = cost.totals(items, "simulator"), cost.totals(items, "setup")
    if args.json:
        json.dump({
            "rates": [{"simulator": r.simulator, "law": r.law, "seconds_per_particle_step":
                       r.seconds, "n_jobs": r.n_jobs, "source": r.source} for r in rates],
            "jobs": [it.row() for it in items],
            "totals": {"simulator": [_total(t) for t in by_sim],
                       "setup": [_total(t) for t in by_setup],
                       "all": {"n_items": len(items), "cpu_s": total}},
            "workers": workers, "wall_clock_s": wall,
            "cores_for_one_day": cores, "longest": longest.row(),
            "within_one_day": {"n_runs": len(fit), "cpu_s": sum(fit),
                               "cores": cost.cores_for(fit)},
            "over_default_timeout": [it.job_id for it in over],
        }, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print_table([h for h, _ in COST_COLUMNS], [[cell(it) for _, cell in COST_COLUMNS]
                                               for it in items])
    settles = sum(it.kind == "settle" for it in items)
    print(f"# {len(items) - settles} jobs" + (f" + {settles} shared settling runs"
                                              if settles else ""))
    print("\nrates [CPU s per particle-step] (a calibrated rate: the median over its jobs):")
    print_table(["simulator", "law", "rate", "jobs", "source"],
                [[r.simulator, r.law or "*", f"{r.seconds:.3g}", str(r.n_jobs or "-"),
                  r.source] for r in rates])
    print("\nper simulator:")
    print_table(["simulator", "jobs", "cpu_h", "cpu_days", "longest_job_h", "cores_one_day"],
                [[t.name, str(t.n_items), _hours(t.seconds), f"{t.seconds / cost.DAY:,.1f}",
                  _hours(t.longest), _cores(cost.cores_for(
                      [it.seconds for it in items if it.simulator == t.name]))]
                 for t in by_sim])
    print("\nper setup:")
    print_table(["setup", "jobs", "cpu_h", "longest_job_h"],
                [[t.name, str(t.n_items), _hours(t.seconds), _hours(t.longest)]
                 for t in sorted(by_setup, key=lambda t: int(t.name))])
    print(f"\ntotal: {_hours(total)} CPU h ({total / cost.DAY:,.1f} CPU days) in {len(items)} "
          f"runs; wall clock on {workers} worker{'s' * (workers > 1)}, longest first: "
          f"{_hours(wall)} h; on any number of workers at least {_hours(longest.seconds)} h "
          "(the longest run)")
    if cores is None:
        print(f"one day: no number of cores: the longest job ({longest.job_id}, setup "
              f"{longest.setup}, {longest.psd}, {longest.law}, {longest.simulator}) alone "
              f"takes {_hours(longest.seconds)} h (the total CPU time alone is "
              f"{math.ceil(total / cost.DAY)} cores × 1 day)")
        print(f"one day, without the {len(seconds) - len(fit)} runs longer than a day: "
              f"{cost.cores_for(fit)} cores for the other {len(fit)} ({_hours(sum(fit))} "
              "CPU h)")
    else:
        print(f"one day: {cores} core{'s' * (cores > 1)} (longest first)")
    if over:
        print(f"warning: {len(over)} runs are expected to take longer than run's default "
              f"--timeout ({DEFAULT_TIMEOUT / 3600:g} h); raise --timeout for them",
              file=sys.stderr)
    return 0


def _cores(n: int | None) -> str:
    return "none (longest job > 1 day)" if n is None else str(n)


def _total(t: cost.Total) -> dict[str, Any]:
    return {"name": t.name, "n_items": t.n_items, "cpu_s": t.seconds, "longest_s": t.longest}

