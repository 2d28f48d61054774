"""``run``, ``run-job``, ``batch-table``, ``collect``, ``report``, ``reproduce``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from comparison.claims import STALE_AFTER
from comparison.commands.common import DEFAULT_TIMEOUT, STUDY_HELP, add_filters, load_jobs
from comparison.config.errors import InputError

if TYPE_CHECKING:
    from comparison.campaigns.campaign import CampaignSummary
from comparison.layout import RESULTS_FILE, SETUP_FILE

#: Printed beside the yade-batch command of ``batch-table`` without ``--run``.
BATCH_WARNING = ("# WARNING: run by hand, yade-batch serves an HTTP status page on ALL "
                 "interfaces (port 9080+, no authentication, a 'stop job' link) and no "
                 "option turns it off; prefer `cohesion-study batch-table ... --run`, which "
                 "binds it to 127.0.0.1, or firewall port 9080+. (The jobs' own YADE "
                 "servers stay on 127.0.0.1: see --executable.)")
#: Wall-time limit per job [s] (6 h).


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register the campaign subcommands."""
    from comparison.commands.common import HelpFormatter

    p = sub.add_parser(
        "run", help="run a study's jobs (skips finished ones), then collect",
        formatter_class=HelpFormatter,
        description="Prepare every selected job in DIR/<job_id>/, run those without a "
        "results.json, write DIR/results.csv. Several runs may share DIR (other terminals, "
        "SLURM array tasks, nodes on a shared file system): each job is claimed "
        "(DIR/<job_id>/claim.json) before it runs, a job a live writer holds is skipped and "
        "a gone writer's claim taken over (docs/how-to/campaigns-on-several-machines.md). "
        "Exit status: 0 when every selected job is ok (or held by another live writer), "
        "1 when one failed (or --check found a mismatch), 3 when one is flagged unstable, "
        "2 on bad input or a tampered job directory, 4 when the disk is full (the job and "
        "path named, the job left not run); --allow-failures keeps 1 and 3 at 0.")
    p.add_argument("study", type=Path, help=STUDY_HELP)
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="campaign directory (created; one sub-directory per job)")
    p.add_argument("--jobs", type=int, default=1, help="jobs run at the same time")
    p.add_argument("--executor", choices=["local", "dask"], default="local",
                   help="local: a process pool on this machine; dask: a Dask scheduler "
                   "(--scheduler), or a LocalCluster of --jobs workers on 127.0.0.1")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="with --executor dask: the scheduler's address, e.g. tcp://host:8786")
    p.add_argument("--threads", type=int, default=1,
                   help="OpenMP threads per YADE job (LIGGGHTS always runs serially)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="SECONDS",
                   help="wall-time limit per job; a job over it is recorded as failed "
                   "(21600 s = 6 h)")
    p.add_argument("--vtk", action="store_true", help="write VTK output for ParaView")
    p.add_argument("--retry-failed", action="store_true", help="re-run failed jobs too")
    p.add_argument("--allow-failures", action="store_true",
                   help="exit 0 even when jobs failed or are flagged unstable")
    p.add_argument("--check", type=int, default=0, metavar="N",
                   help="afterwards reproduce N sampled finished jobs (exit 1 on a mismatch)")
    p.add_argument("--report", action="store_true", help="write the report afterwards")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--stale-after", type=float, default=STALE_AFTER, metavar="SECONDS",
                   help="a claim whose heartbeat is older than this is taken over (its "
                   "writer is gone); heartbeats come every tenth of it, at most every 30 s")
    add_filters(p)
    p.set_defaults(func=_run)

    p = sub.add_parser("status", help="what a campaign directory holds: jobs done, failed, "
                       "running (where, since when), stale and left", formatter_class=HelpFormatter,
                       description="Read DIR (the --out of run) and list its jobs by state: "
                       "done, failed, running (the claim's host and pid, since when, its "
                       "last heartbeat), stale (a claim whose writer is gone: the next run "
                       "takes it over) and left, with the modelled cost of the jobs left. "
                       "Reads only; safe while runs write to DIR.")
    p.add_argument("dir", type=Path, help="campaign directory (the --out of run)")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.set_defaults(func=_status)

    p = sub.add_parser("run-job", help="run one prepared job directory in its simulator",
                       formatter_class=HelpFormatter,
                       description="Run one prepared job (verified against its id first) and "
                       "write JOBDIR/results.json; exit 1 when the job failed, or when a live "
                       "writer (a `run` on its directory) holds the job's claim.")
    p.add_argument("jobdir", type=Path, help="a prepared job directory, DIR/<job_id>")
    p.add_argument("--threads", type=int, default=1, help="OpenMP threads (YADE jobs)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="SECONDS",
                   help="wall-time limit; over it the job is recorded as failed (21600 s = 6 h)")
    p.add_argument("--vtk", action="store_true", help="write VTK output for ParaView")
    p.set_defaults(func=_run_job)

    p = sub.add_parser("batch-table", help="prepare a study's YADE jobs and write a "
                       "yade-batch table for them", formatter_class=HelpFormatter,
                       description="Prepare the selected YADE jobs, write "
                       "DIR/yade-batch.table and, with --run, run it with yade-batch (its "
                       "HTTP status page bound to 127.0.0.1) and write each job's "
                       "results.json. Without --run it prints the yade-batch command, whose "
                       "status page listens on all interfaces.")
    p.add_argument("study", type=Path, help=STUDY_HELP)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="campaign directory")
    p.add_argument("--threads", type=int, default=1, help="OpenMP threads per job")
    p.add_argument("--run", action="store_true",
                   help="also run the table with yade-batch (status page on loopback only) "
                   "and write each job's results.json")
    p.add_argument("--jobs", type=int, default=1, help="with --run: jobs at once")
    add_filters(p)
    p.set_defaults(func=_batch_table)

    p = sub.add_parser("collect", help="write DIR/results.csv, one row per job",
                       formatter_class=HelpFormatter)
    p.add_argument("dir", type=Path, help="campaign directory (the --out of run)")
    p.set_defaults(func=_collect)

    p = sub.add_parser("report", help="write DIR/report/index.html with its figures",
                       formatter_class=HelpFormatter)
    p.add_argument("dir", type=Path, help="campaign directory (the --out of run)")
    p.add_argument("--gallery", type=Path, metavar="DEST",
                   help="also copy the report into DEST with a README.md giving the commands, "
                   "date, versions and machine that produced it (docs/gallery/ is one)")
    p.set_defaults(func=_report)

    p = sub.add_parser("reproduce", help="re-run a finished job and compare with its record",
                       formatter_class=HelpFormatter,
                       description="Verify a finished job directory against its id and "
                       "recorded hashes (exit 2 if it was tampered with), re-run it in a "
                       "scratch copy and compare (exit 1 on a mismatch).")
    p.add_argument("jobdir", type=Path, help="a finished job directory, DIR/<job_id>")
    p.add_argument("--rtol", type=float, default=1e-6,
                   help="relative tolerance when a bitwise comparison does not apply")
    p.set_defaults(func=_reproduce)


def _run(args: argparse.Namespace) -> int:
    from comparison.backends import RunOptions
    from comparison.campaigns.aggregate import job_table
    from comparison.campaigns.campaign import DISK_FULL_ERRNOS, record_campaign, run_campaign
    from comparison.commands.common import EXIT_FAILED, EXIT_NO_SPACE, EXIT_OK, EXIT_UNSTABLE
    from comparison.jobs import prepare

    if args.jobs < 1 or args.threads < 1:
        raise InputError("--jobs and --threads must be >= 1")
    if args.timeout <= 0:
        raise InputError(f"--timeout must be > 0 seconds (got {args.timeout:g})")
    if args.check < 0:
        raise InputError(f"--check must be >= 0 (got {args.check})")
    if args.scheduler and args.executor != "dask":
        raise InputError("--scheduler is only used with --executor dask",
                         fix="add --executor dask, or drop --scheduler")
    if not args.stale_after > 0:
        raise InputError(f"--stale-after must be > 0 seconds (got {args.stale_after:g})")
    study, jobs = load_jobs(args)
    out = args.out.resolve()
    # verifies every existing job directory (TamperedJob, exit 2) before anything is written
    list(prepare(jobs, out))
    record_campaign(out, args.study, study)

    def took_over(job_id: str, old: dict[str, Any]) -> None:
        print(f"cohesion-study: warning: job {job_id}: took over the claim of {old.get('host')} "
              f"pid {old.get('pid')} (writer {old.get('writer')}, since "
              f"{old.get('started_utc')}): {old.get('reason')}", file=sys.stderr)

    _terminate_as_interrupt()
    summary = run_campaign(
        jobs, out, workers=args.jobs, executor=args.executor, scheduler=args.scheduler,
        options=RunOptions(timeout=args.timeout, threads=args.threads, vtk=args.vtk,
                           stale_after=args.stale_after),
        retry_failed=args.retry_failed, progress=not args.no_progress,
        stale_after=args.stale_after, on_takeover=took_over,
    )
    try:
        table = f"table {args.out / 'results.csv'} ({len(job_table(out))} rows)"
    except OSError as err:
        if not (summary.not_run and err.errno in DISK_FULL_ERRNOS):
            raise
        table = "no table (the disk is full)"
    print(f"{args.out}: {summary_text(summary)}; {table}")
    for job_id, claim in sorted(summary.held.items()):
        print(f"  held by another writer: job {job_id}: {claim.get('host')} pid "
              f"{claim.get('pid')} (writer {claim.get('writer')}) since "
              f"{claim.get('started_utc')}")
    # this writer answers for its own jobs: not those live writers hold or took from it
    own = [j.job_id for j in jobs if j.job_id not in summary.held
           and j.job_id not in summary.not_run and j.job_id not in summary.lost]
    failed, unstable = _outcomes(out, own)
    for line in failed:
        print(f"cohesion-study: error: {line}", file=sys.stderr)
    for line in unstable:
        print(f"cohesion-study: warning: {line}", file=sys.stderr)
    code = EXIT_OK
    if failed and not args.allow_failures:
        code = EXIT_FAILED
    elif unstable and not args.allow_failures:
        code = EXIT_UNSTABLE
    if summary.not_run:
        print(f"cohesion-study: error: {_disk_full_line(out, jobs, summary.not_run)}",
              file=sys.stderr)
        code = EXIT_NO_SPACE
    if args.check:
        code = _check(out, args.check) or code
    if args.report:
        from comparison.report import write_report

        print(f"report: {write_report(out)}")
    return code


def _terminate_as_interrupt() -> None:
    """SIGTERM (``scancel``, a SLURM preemption, ``kill``) ends the run as Ctrl-C does: the
    pool's workers (which inherit the handler) stop their simulators and remove their
    claims, so other writers take the jobs over at once rather than after --stale-after."""
    import signal

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, interrupt)


def summary_text(summary: CampaignSummary) -> str:
    """``N jobs, S already finished, R run (O ok, F failed)`` and, where there were some,
    the jobs other writers finished or hold, the claims taken over, the jobs not run."""
    text = (f"{summary.total} jobs, {summary.skipped} already finished, {summary.ran} run "
            f"({summary.ok} ok, {summary.failed} failed)")
    extra = [(summary.elsewhere, "finished by other writers"),
             (len(summary.held), "held by other writers (running)"),
             (len(summary.taken_over), "claims taken over"),
             (len(summary.lost), "claims lost while running"),
             (len(summary.not_run), "not run (disk full)")]
    return text + "".join(f", {n} {what}" for n, what in extra if n)


def _disk_full_line(out: Path, jobs: list[Any], not_run: dict[str, str]) -> str:
    """The disk-full error: the job and path, and the space the jobs left need."""
    import shutil

    from comparison.campaigns.campaign import disk_needs, job_status

    first = sorted(not_run)[0]
    for job_id, what in sorted(not_run.items()):
        if not what.startswith("not started"):
            first = job_id
            break
    left = [j for j in jobs if job_status(out / j.job_id) == "missing"]
    need = sum(disk_needs(left, out).values())
    free = shutil.disk_usage(out).free
    return (f"job {first}: no space left on the device writing {not_run[first]}; "
            f"{len(not_run)} job(s) not run (recorded as not run, not failed); the "
            f"{len(left)} job(s) left need about {need / 1e6:.1f} MB by the cost model "
            f"(comparison/campaigns/cost.py), {free / 1e6:.2f} MB are free under {out} "
            "(fix: free space there, then run the same command again)")


def _outcomes(out: Path, job_ids: list[str]) -> tuple[list[str], list[str]]:
    """One line per failed and per unstable job among ``job_ids`` (results.json verified)."""
    from comparison.claims import held_live
    from comparison.integrity import verify_results

    failed, unstable = [], []
    for job_id in job_ids:
        jobdir = out / job_id
        if held_live(jobdir):  # another writer runs it now (again): its answer, not ours
            continue
        if not (jobdir / RESULTS_FILE).exists():
            failed.append(f"job {job_id} left no results.json")
            continue
        res = verify_results(jobdir)
        if res.get("status") != "ok":
            log = f" (log: {jobdir / res['log']})" if res.get("log") else ""
            failed.append(f"job {job_id} failed: {res.get('failure_reason')}{log}")
        elif res.get("stable", True) is False:
            unstable.append(f"job {job_id} is flagged unstable "
                            f"(instability_gap {res.get('instability_gap')})")
        elif res.get("strength_stable", True) is False:
            unstable.append(f"job {job_id} is flagged unstable in the diametral test "
                            f"(platen gap {res.get('strength_instability_gap')})")
    return failed, unstable


def _check(out: Path, n: int) -> int:
    from comparison.commands.common import EXIT_FAILED
    from comparison.diagnostics.reproduce import reproduce, sample_finished

    code = 0
    for d in sample_finished(out, n):
        verdict = reproduce(d)
        print(verdict.render())
        code = code or (0 if verdict.ok else EXIT_FAILED)
    return code


def _run_job(args: argparse.Namespace) -> int:
    from comparison.backends import RunOptions, run_job
    from comparison.commands.common import EXIT_FAILED
    from comparison.integrity import verify_inputs

    if args.threads < 1 or args.timeout <= 0:
        raise InputError("--threads must be >= 1 and --timeout > 0")
    from comparison import claims

    jobdir = args.jobdir.resolve()
    verify_inputs(jobdir)
    got = claims.try_claim(jobdir, claims.this_writer())  # as `run` does, beside its writers
    if isinstance(got, claims.Claim):
        print(f"cohesion-study: error: job {jobdir.name} is being run by {got.describe()}: "
              f"not run twice (see `cohesion-study status {jobdir.parent}`)", file=sys.stderr)
        return EXIT_FAILED
    with got:
        res = run_job(jobdir, RunOptions(timeout=args.timeout, threads=args.threads,
                                         vtk=args.vtk), before_write=got.check)
    json.dump({k: res.get(k) for k in ("status", "failure_reason", "max_punch_force",
                                       "eliminated_contacts_percent", "porosity_initial",
                                       "porosity_final", "wall_time", "n_steps")},
              sys.stdout, indent=1)
    sys.stdout.write("\n")
    if res["status"] == "ok":
        return 0
    log = f" (log: {jobdir / res['log']})" if res.get("log") else ""
    print(f"cohesion-study: error: job {jobdir.name} failed: {res.get('failure_reason')}{log}",
          file=sys.stderr)
    return EXIT_FAILED


def _batch_table(args: argparse.Namespace) -> int:
    import shlex

    from comparison.campaigns.batch import (
        batch_command,
        batch_results,
        run_batch,
        write_batch_table,
    )
    from comparison.commands.common import EXIT_FAILED
    from comparison.jobs import prepare

    if args.jobs < 1 or args.threads < 1:
        raise InputError("--jobs and --threads must be >= 1")
    _study, jobs = load_jobs(args)
    args.out = args.out.resolve()
    yade_jobs = [j for j in jobs if j.simulator == "yade"]
    if not yade_jobs:
        raise InputError("no YADE job selected", file=str(args.study),
                         fix="include yade in `simulators` or drop --simulator")
    dirs = [d for _, d, _ in prepare(yade_jobs, args.out)]
    table = write_batch_table(dirs, args.out, threads=args.threads)
    print(f"{table}: {len(dirs)} YADE jobs")
    if not args.run:
        print(BATCH_WARNING)
        print("run it with: " + " ".join(shlex.quote(a) for a in batch_command(
            table, jobs=args.jobs, job_threads=args.threads, loopback=False)))
        return 0
    run_batch(table, jobs=args.jobs, job_threads=args.threads)
    records = {d: batch_results(d) for d in dirs}
    statuses = [r["status"] for r in records.values()]
    print(f"yade-batch: {statuses.count('ok')} ok, {len(statuses) - statuses.count('ok')} "
          f"failed (log {table.with_suffix('.log')})")
    for d, res in records.items():
        if res["status"] != "ok":
            log = f" (log: {d / res['log']})" if res.get("log") else ""
            print(f"cohesion-study: error: job {d.name} failed: {res.get('failure_reason')}"
                  f"{log}", file=sys.stderr)
    return 0 if all(s == "ok" for s in statuses) else EXIT_FAILED


def _status(args: argparse.Namespace) -> int:
    import time

    from comparison.campaigns.status import STATES, campaign_status, render

    _need_dir(args.dir)
    now = time.time()
    states = campaign_status(args.dir)
    if args.json:
        json.dump({"dir": str(args.dir),
                   "counts": {s: sum(j.state == s for j in states) for s in STATES},
                   "jobs": [j.row(now) for j in states]}, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print("\n".join(render(args.dir, states, now)))
    return 0


def _collect(args: argparse.Namespace) -> int:
    from comparison.campaigns.aggregate import job_table

    _need_dir(args.dir)
    _verify_campaign(args.dir)
    df = job_table(args.dir)
    print(f"{args.dir / 'results.csv'}: {len(df)} jobs "
          + ", ".join(f"{k} {v}" for k, v in df["status"].value_counts().items()))
    return 0


def _report(args: argparse.Namespace) -> int:
    from comparison.report import write_report

    _need_dir(args.dir)
    _verify_campaign(args.dir)
    if args.gallery:
        import shlex

        from comparison.report.gallery import write_gallery

        command = shlex.join(["cohesion-study", *sys.argv[1:]])
        print(write_gallery(args.dir, args.gallery, command))
        return 0
    print(write_report(args.dir))
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from comparison.diagnostics.reproduce import reproduce

    _need_dir(args.jobdir, "a finished job directory, DIR/<job_id>")
    verdict = reproduce(args.jobdir, rtol=args.rtol)
    print(verdict.render())
    return 0 if verdict.ok else 1


def _verify_campaign(out: Path) -> None:
    """Every job directory of a campaign against its id and hashes (TamperedJob: exit 2)."""
    from comparison.integrity import verify_jobdir

    for d in sorted(Path(out).iterdir()):
        if d.is_dir() and not d.name.startswith("_") and (d / SETUP_FILE).exists():
            verify_jobdir(d)


def _need_dir(path: Path, what: str = "a campaign directory (the --out of run)") -> None:
    if not path.is_dir():
        raise InputError("not a directory", file=str(path), fix=f"give {what}")
