"""Run a study's job matrix: skip what is finished, run the rest in parallel.

Every job runs in its content-addressed directory through
:func:`comparison.backends.run_job`, which writes ``results.json`` atomically
at the very end: a job is finished exactly when that file exists. Killing the
campaign at any moment therefore loses nothing finished, and the next ``run``
continues with the jobs that have no results yet.

Executors: ``local`` (a process pool on this machine, ``--jobs N`` workers)
and ``dask`` (a Dask distributed scheduler at ``--scheduler ADDRESS``, or a
LocalCluster of ``--jobs`` workers when no address is given). Each job is one
task; a task's failure is recorded in its results.json and never stops others.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparison import results
from comparison.backends import RunOptions, run_job
from comparison.jobs import Job, prepare


@dataclass(frozen=True)
class CampaignSummary:
    """What a campaign did."""

    total: int
    skipped: int
    ran: int
    ok: int
    failed: int


def job_status(jobdir: Path) -> str:
    """``ok``, ``failed`` or ``missing`` (not run yet, or killed before the end)."""
    path = jobdir / results.RESULTS_FILE
    try:
        return str(json.loads(path.read_text()).get("status", "missing"))
    except (OSError, json.JSONDecodeError):
        return "missing"


def _run_one(jobdir: str, options: RunOptions) -> tuple[str, str, float | None]:
    """Worker entry point (picklable): run a job and report its status."""
    res = run_job(Path(jobdir), options)
    return jobdir, str(res["status"]), res.get("wall_time")


def pending(directories: Iterable[Path], retry_failed: bool) -> list[Path]:
    """The job directories that still need a run."""
    todo = []
    for d in directories:
        status = job_status(d)
        if status == "missing" or (status == "failed" and retry_failed):
            todo.append(d)
    return todo


def run_campaign(
    jobs: list[Job],
    out: Path,
    *,
    workers: int = 1,
    executor: str = "local",
    scheduler: str | None = None,
    options: RunOptions | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    on_done: Callable[[str, str], None] | None = None,
) -> CampaignSummary:
    """Prepare every job in ``out`` and run those not finished yet."""
    options = options or RunOptions()
    dirs = [d for _, d, _ in prepare(jobs, out)]
    todo = pending(dirs, retry_failed)
    # cheap jobs first gives an early, honest ETA; then by id for determinism
    cost = {job_dir: job.schedule.end / job.timestep * job.setup_particles
            for job, job_dir in zip(jobs, dirs, strict=True)}
    todo.sort(key=lambda d: (cost[d], d.name))
    bar = _progress(len(todo), progress)
    ok = failed = 0

    def done(jobdir: str, status: str) -> None:
        nonlocal ok, failed
        ok += status == "ok"
        failed += status != "ok"
        bar.update(1)
        bar.set_postfix(ok=ok, failed=failed, refresh=False)
        if on_done:
            on_done(jobdir, status)

    try:
        if executor == "local":
            _run_local(todo, workers, options, done)
        elif executor == "dask":
            _run_dask(todo, workers, scheduler, options, done)
        else:
            raise ValueError(f"unknown executor {executor!r}; allowed: local, dask")
    finally:
        bar.close()
    return CampaignSummary(len(dirs), len(dirs) - len(todo), len(todo), ok, failed)


def _progress(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="job", disable=not enabled, file=sys.stderr,
                dynamic_ncols=True, smoothing=0.1)


def _run_local(todo: list[Path], workers: int, options: RunOptions,
               done: Callable[[str, str], None]) -> None:
    if not todo:
        return
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {pool.submit(_run_one, str(d), options): d for d in todo}
        try:
            remaining = set(futures)
            while remaining:
                finished, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                for fut in finished:
                    d = futures[fut]
                    try:
                        jobdir, status, _ = fut.result()
                    except Exception as err:  # a worker died: record, go on
                        _record_crash(d, err)
                        jobdir, status = str(d), "failed"
                    done(jobdir, status)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _run_dask(todo: list[Path], workers: int, scheduler: str | None, options: RunOptions,
              done: Callable[[str, str], None]) -> None:
    from dask.distributed import Client, LocalCluster, as_completed

    if not todo:
        return
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1,
                               processes=True, dashboard_address=None, host="127.0.0.1")
        client = Client(cluster)
    try:
        futures = {client.submit(_run_one, str(d), options, pure=False, key=f"job-{d.name}"): d
                   for d in todo}
        for fut in as_completed(list(futures)):
            d = futures[fut]
            try:
                jobdir, status, _ = fut.result()
            except Exception as err:
                _record_crash(d, err)
                jobdir, status = str(d), "failed"
            done(jobdir, status)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _record_crash(jobdir: Path, err: BaseException) -> None:
    """A worker that died without writing results: record why, keep going."""
    from comparison.backends import load_setup
    from comparison.integrity import write_results

    try:
        setup = load_setup(jobdir)
        spec = setup["spec"]
        res = results.failed_results(setup["job_id"], spec["simulator"], spec["law"],
                                     f"worker crashed: {type(err).__name__}: {err}")
    except Exception:
        res = results.failed_results(jobdir.name, "unknown", "unknown",
                                     f"worker crashed: {type(err).__name__}: {err}")
    write_results(jobdir, res)
