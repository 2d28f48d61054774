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

Jobs start longest first by the cost model (:mod:`comparison.campaigns.cost`, rated on the
selected jobs already finished in the campaign where there are some), so
parallel workers finish together; the progress bar counts modelled CPU seconds, so its ETA is the
remaining modelled cost over the rate observed so far, not a job count.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparison.backends import RunOptions, run_job
from comparison.campaigns import cost
from comparison.jobs import Job, prepare
from comparison.measure import results


@dataclass(frozen=True)
class CampaignSummary:
    """What a campaign did."""

    total: int
    skipped: int
    ran: int
    ok: int
    failed: int


#: The study a campaign directory was last run with (``run`` writes it).
CAMPAIGN_FILE = "campaign.json"


def record_campaign(out: Path, study_path: Path, study: object) -> None:
    """Write ``out/campaign.json``: the study file's path, the study as loaded and the
    command line that ran it."""
    import shlex

    from comparison.config.schema import to_plain
    from comparison.io import write_json_atomic

    write_json_atomic(out / CAMPAIGN_FILE, {
        "study_file": str(study_path), "study": to_plain(study),
        "command": shlex.join(["cohesion-study", *sys.argv[1:]])})


def campaign_record(out: Path) -> dict[str, Any] | None:
    """``out/campaign.json`` (study file, study, command), or None without one."""
    try:
        data = json.loads((Path(out) / CAMPAIGN_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def campaign_study(out: Path) -> dict[str, Any] | None:
    """The study ``out/campaign.json`` records (plain data), or None without one."""
    study = (campaign_record(out) or {}).get("study")
    return study if isinstance(study, dict) else None


def job_status(jobdir: Path) -> str:
    """``ok``, ``failed`` or ``missing`` (not run yet, or killed before the end)."""
    return job_status_file(jobdir / results.RESULTS_FILE)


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
    model = modelled_costs(jobs, out)
    # longest first (by the cost model), so parallel workers finish together; ties by id
    rank = {name: i for i, name in
            enumerate(cost.longest_first({d.name: model.jobs[d.name] for d in todo}))}
    todo.sort(key=lambda d: rank[d.name])
    remaining = model.remaining(d.name for d in todo)
    bar = _progress(remaining, len(todo), progress)
    ok = failed = 0
    settled: set[str] = set()

    def done(jobdir: str, status: str) -> None:
        nonlocal ok, failed
        ok += status == "ok"
        failed += status != "ok"
        name = Path(jobdir).name
        step = model.jobs[name]
        key = model.settle_of.get(name)
        if key in model.settles and key not in settled:  # its bed is settled by now
            settled.add(key)
            step += model.settles[key]
        bar.set_postfix_str(_postfix(ok + failed, len(todo), ok, failed), refresh=False)
        bar.update(step)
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


@dataclass(frozen=True)
class ModelledCosts:
    """Expected CPU seconds of a campaign's jobs and of the shared settling runs still due.

    ``jobs``: job id -> seconds; ``settles``: settle hash -> seconds, only the
    runs not settled yet in the campaign; ``settle_of``: job id -> the settle
    hash it starts from.
    """

    jobs: dict[str, float]
    settles: dict[str, float]
    settle_of: dict[str, str]

    def remaining(self, job_ids: Iterable[str]) -> float:
        """Modelled cost of running ``job_ids``, with the settling runs they still need."""
        job_ids = list(job_ids)
        keys = {self.settle_of[j] for j in job_ids if j in self.settle_of} & set(self.settles)
        return sum(self.jobs[j] for j in job_ids) + sum(self.settles[k] for k in keys)


def modelled_costs(jobs: list[Job], out: Path) -> ModelledCosts:
    """The cost model of ``jobs`` in ``out`` (:mod:`comparison.campaigns.cost`).

    Rates come from those of ``jobs`` that finished in ``out`` where there are
    some, else from the defaults; the ETA only needs their ratios, the observed
    rate does the rest.
    """
    from comparison.backends import SETTLE_STATUS_FILE, SHARED_SETTLE_DIR

    calibrated = cost.rates_from(cost.samples_of(out / j.job_id for j in jobs), str(out))
    items = cost.work_items(jobs, cost.rate_table(calibrated))
    settles = {}
    for it in items:
        status = out / it.job_id / SETTLE_STATUS_FILE
        if it.kind == "settle" and job_status_file(status) != "ok":
            settles[it.job_id.removeprefix(f"{SHARED_SETTLE_DIR}/")] = it.seconds
    return ModelledCosts({it.job_id: it.seconds for it in items if it.kind == "job"}, settles,
                         {it.job_id: it.settle_key for it in items if it.settle_key})


def job_status_file(path: Path) -> str:
    """The ``status`` of a JSON status file, ``missing`` when absent or unreadable."""
    try:
        return str(json.loads(path.read_text()).get("status", "missing"))
    except (OSError, json.JSONDecodeError, AttributeError):
        return "missing"


def _postfix(n_done: int, n_jobs: int, ok: int, failed: int) -> str:
    return f"{n_done}/{n_jobs} jobs, ok={ok}, failed={failed}"


def _progress(total: float, n_jobs: int, enabled: bool) -> Any:
    """A bar over modelled CPU seconds: its ETA is remaining modelled cost / observed rate."""
    from tqdm import tqdm

    return tqdm(total=total, disable=not enabled, file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1, bar_format="{l_bar}{bar}| [{elapsed}<{remaining}{postfix}]",
                postfix=_postfix(0, n_jobs, 0, 0))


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

    reason = f"worker crashed: {type(err).__name__}: {err}"
    try:
        res = results.failed_results(jobdir, load_setup(jobdir), reason)
    except Exception:  # no usable setup.json: the record names the directory
        res = results.failed_results(jobdir, None, reason)
    write_results(jobdir, res)
