"""``run``, ``run-job``, ``batch-table``, ``collect``, ``report``, ``reproduce``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from comparison.commands.study import load_jobs
from comparison.errors import InputError

CAMPAIGN_FILE = "campaign.json"


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register the campaign subcommands."""
    from comparison.commands.study import _filters

    p = sub.add_parser("run", help="run a study's jobs (skips finished ones), then collect")
    p.add_argument("study", type=Path)
    p.add_argument("--out", type=Path, required=True, help="campaign directory")
    p.add_argument("--jobs", type=int, default=1, help="parallel jobs (default 1)")
    p.add_argument("--executor", choices=["local", "dask"], default="local")
    p.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786)")
    p.add_argument("--threads", type=int, default=1, help="threads per job (YADE)")
    p.add_argument("--timeout", type=float, default=6 * 3600.0, help="seconds per job")
    p.add_argument("--vtk", action="store_true", help="write VTK output for ParaView")
    p.add_argument("--retry-failed", action="store_true", help="re-run failed jobs too")
    p.add_argument("--check", type=int, default=0, metavar="N",
                   help="afterwards reproduce N sampled finished jobs")
    p.add_argument("--report", action="store_true", help="write the report afterwards")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _filters(p)
    p.set_defaults(func=_run)

    p = sub.add_parser("run-job", help="run one prepared job directory in its simulator")
    p.add_argument("jobdir", type=Path)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--timeout", type=float, default=6 * 3600.0)
    p.add_argument("--vtk", action="store_true", help="write VTK output for ParaView")
    p.set_defaults(func=_run_job)

    p = sub.add_parser("batch-table", help="prepare a study's YADE jobs and write a "
                       "yade-batch table for them")
    p.add_argument("study", type=Path)
    p.add_argument("--out", type=Path, required=True, help="campaign directory")
    p.add_argument("--threads", type=int, default=1, help="OpenMP threads per job")
    p.add_argument("--run", action="store_true",
                   help="also run the table with yade-batch (status page on loopback only) "
                   "and write each job's results.json")
    p.add_argument("--jobs", type=int, default=1, help="with --run: jobs at once")
    _filters(p)
    p.set_defaults(func=_batch_table)

    p = sub.add_parser("collect", help="write DIR/results.csv, one row per job")
    p.add_argument("dir", type=Path)
    p.set_defaults(func=_collect)

    p = sub.add_parser("report", help="write DIR/report/index.html with its figures")
    p.add_argument("dir", type=Path)
    p.set_defaults(func=_report)

    p = sub.add_parser("reproduce", help="re-run a finished job and compare with its record")
    p.add_argument("jobdir", type=Path)
    p.add_argument("--rtol", type=float, default=1e-6,
                   help="relative tolerance when a bitwise comparison does not apply")
    p.set_defaults(func=_reproduce)


def _record_campaign(out: Path, study_path: Path, study: object) -> None:
    from comparison.io import write_json_atomic
    from comparison.schema import to_plain

    write_json_atomic(out / CAMPAIGN_FILE, {"study_file": str(study_path),
                                            "study": to_plain(study)})


def _margins(out: Path) -> object:
    from comparison.report import Margins

    try:
        data = json.loads((out / CAMPAIGN_FILE).read_text())["study"]["margins"]
        return Margins(**data)
    except (OSError, KeyError, TypeError, json.JSONDecodeError):
        return Margins()


def _run(args: argparse.Namespace) -> int:
    from comparison.aggregate import collect
    from comparison.backends import RunOptions
    from comparison.campaign import run_campaign

    if args.jobs < 1 or args.threads < 1:
        raise InputError("--jobs and --threads must be >= 1")
    study, jobs = load_jobs(args)
    args.out.mkdir(parents=True, exist_ok=True)
    _record_campaign(args.out, args.study, study)
    summary = run_campaign(
        jobs, args.out, workers=args.jobs, executor=args.executor, scheduler=args.scheduler,
        options=RunOptions(timeout=args.timeout, threads=args.threads, vtk=args.vtk),
        retry_failed=args.retry_failed, progress=not args.no_progress,
    )
    table = collect(args.out)
    print(f"{args.out}: {summary.total} jobs, {summary.skipped} already finished, "
          f"{summary.ran} run ({summary.ok} ok, {summary.failed} failed); "
          f"table {args.out / 'results.csv'} ({len(table)} rows)")
    code = 0
    if args.check:
        code = _check(args.out, args.check)
    if args.report:
        from comparison.report import write_report

        print(f"report: {write_report(args.out, _margins(args.out))}")
    return code


def _check(out: Path, n: int) -> int:
    from comparison.reproduce import reproduce, sample_finished

    code = 0
    for d in sample_finished(out, n):
        verdict = reproduce(d)
        print(verdict.render())
        code = code or (0 if verdict.ok else 1)
    return code


def _run_job(args: argparse.Namespace) -> int:
    from comparison.backends import RunOptions, run_job

    res = run_job(args.jobdir, RunOptions(timeout=args.timeout, threads=args.threads,
                                          vtk=args.vtk))
    json.dump({k: res.get(k) for k in ("status", "failure_reason", "max_punch_force",
                                       "eliminated_contacts_percent", "porosity_initial",
                                       "porosity_final", "wall_time", "n_steps")},
              sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0 if res["status"] == "ok" else 1


def _batch_table(args: argparse.Namespace) -> int:
    import shlex

    from comparison.batch import batch_command, collect, run_batch, write_batch_table
    from comparison.jobs import prepare

    _study, jobs = load_jobs(args)
    yade_jobs = [j for j in jobs if j.simulator == "yade"]
    if not yade_jobs:
        raise InputError("no YADE job selected", file=str(args.study),
                         fix="include yade in `simulators` or drop --simulator")
    dirs = [d for _, d, _ in prepare(yade_jobs, args.out)]
    table = write_batch_table(dirs, args.out, threads=args.threads)
    print(f"{table}: {len(dirs)} YADE jobs")
    if not args.run:
        print("run it with: " + " ".join(shlex.quote(a) for a in batch_command(
            table, jobs=args.jobs, job_threads=args.threads, loopback=False)))
        return 0
    run_batch(table, jobs=args.jobs, job_threads=args.threads)
    statuses = [collect(d)["status"] for d in dirs]
    print(f"yade-batch: {statuses.count('ok')} ok, {len(statuses) - statuses.count('ok')} "
          f"failed (log {table.with_suffix('.log')})")
    return 0 if all(s == "ok" for s in statuses) else 1


def _collect(args: argparse.Namespace) -> int:
    from comparison.aggregate import collect

    _need_dir(args.dir)
    df = collect(args.dir)
    print(f"{args.dir / 'results.csv'}: {len(df)} jobs "
          + ", ".join(f"{k} {v}" for k, v in df["status"].value_counts().items()))
    return 0


def _report(args: argparse.Namespace) -> int:
    from comparison.report import write_report

    _need_dir(args.dir)
    print(write_report(args.dir, _margins(args.dir)))
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from comparison.reproduce import reproduce

    _need_dir(args.jobdir)
    verdict = reproduce(args.jobdir, rtol=args.rtol)
    print(verdict.render())
    return 0 if verdict.ok else 1


def _need_dir(path: Path) -> None:
    if not path.is_dir():
        raise InputError("not a directory", file=str(path), fix="give a campaign directory")
