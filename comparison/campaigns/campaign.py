"""Run a study's job matrix: skip what is finished, run the rest in parallel.

Every job runs in its content-addressed directory through
:func:`comparison.backends.run_job`, which writes ``results.json`` atomically
at the very end: a job is finished exactly when that file exists. Killing the
campaign at any moment therefore loses nothing finished, and the next ``run``
continues with the jobs that have no results yet.

Several campaigns may share a directory (terminals, SLURM array tasks, nodes on one
file system, a pool beside a Dask run): a worker claims each job before it runs it
(:mod:`comparison.claims`), skips a job a live writer holds, takes over the
claim of a writer that is gone, and leaves a job another writer finished meanwhile;
the summary says which (docs/how-to/campaigns-on-several-machines.md). A job that cannot be
written for a full disk is left not run, its directory as prepared, and no further job
starts.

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

import errno
import json
import os
import shutil
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from comparison import claims
from comparison.backends import RunOptions, run_job
from comparison.campaigns import cost
from comparison.jobs import Job, prepare
from comparison.layout import CLAIM_FILE, INPUT_FILES, OPTIONAL_INPUT_FILES, SETUP_FILE
from comparison.measure import results


@dataclass(frozen=True)
class CampaignSummary:
    """What a campaign did (this writer's share of it, when several share the directory).

    ``ran`` counts the jobs this writer ran (``ok`` + ``failed``); ``elsewhere`` those
    another writer finished while this one ran; ``held`` the claims of live writers
    this one left alone (job id -> claim, :mod:`comparison.claims`);
    ``taken_over`` the stale claims it took over (job id -> the old claim and why);
    ``not_run`` the jobs left because the disk is full (job id -> the path that could
    not be written, with the error), ``lost`` the jobs whose claim was taken over
    while they ran (job id -> why; their records are the other writer's).
    """

    total: int
    skipped: int
    ran: int
    ok: int
    failed: int
    elsewhere: int = 0
    held: dict[str, dict[str, Any]] = field(default_factory=dict)
    taken_over: dict[str, dict[str, Any]] = field(default_factory=dict)
    not_run: dict[str, str] = field(default_factory=dict)
    lost: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Outcome:
    """What a worker did with one job (picklable: it comes back from pool or Dask workers).

    ``status``: ``ok`` | ``failed`` (it ran), ``held`` (a live writer holds it:
    ``claim``), ``elsewhere`` (another writer finished it first), ``nospace`` (not
    run, the disk is full: ``path``, ``reason``), ``lost`` (its claim was taken over
    while it ran, nothing recorded).
    """

    jobdir: str
    status: str
    wall_time: float | None = None
    claim: dict[str, Any] | None = None
    took_over: dict[str, Any] | None = None
    path: str | None = None
    reason: str | None = None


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


def fingerprint(jobdir: Path) -> str | None:
    """What a job's record is now: its digest, None without one (to tell whether another
    writer wrote it since)."""
    path = Path(jobdir) / results.RESULTS_FILE
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    try:
        return str(json.loads(text).get("record_sha256"))
    except (json.JSONDecodeError, AttributeError):
        return f"unreadable {path.stat().st_mtime_ns}"


#: Errors of a full file system (or of a full quota).
DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def _run_one(jobdir: str, options: RunOptions, writer: str = "",
             stale_after: float = claims.STALE_AFTER, seen: str | None = None,
             room: float = 0.0) -> Outcome:
    """Worker entry point (picklable): claim a job, run it unless another writer holds or
    finished it, report what happened (:class:`Outcome`).

    ``seen`` is the job's record when the campaign planned it (:func:`fingerprint`),
    ``room`` the bytes it needs by the cost model: a job that failed with less free
    space than that, or could not write, was not run, and its directory is put back
    as ``prepare`` left it.
    """
    try:
        return _claimed_run(Path(jobdir), options, writer, stale_after, seen, room)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (`run` makes it one): the job's claim
        import multiprocessing  # is released by now; a worker process takes no next job

        if multiprocessing.parent_process() is not None:
            os._exit(130)
        raise


def _claimed_run(d: Path, options: RunOptions, writer: str, stale_after: float,
                 seen: str | None, room: float) -> Outcome:
    jobdir = str(d)
    try:
        got = claims.try_claim(d, writer or claims.this_writer(), stale_after)
    except OSError as err:
        if err.errno not in DISK_FULL_ERRNOS:
            raise
        return Outcome(jobdir, "nospace", path=str(err.filename or d),
                       reason=err.strerror or str(err))
    if isinstance(got, claims.Claim):
        return Outcome(jobdir, "held", claim=got.as_dict())
    with got:
        if fingerprint(d) != seen:
            return Outcome(jobdir, "elsewhere", reason=job_status(d))
        took_over = got.claim.took_over
        try:
            res = run_job(d, options, before_write=got.check)
        except claims.ClaimLost as err:
            return Outcome(jobdir, "lost", reason=str(err), took_over=took_over)
        except OSError as err:
            if err.errno not in DISK_FULL_ERRNOS:
                raise
            _unrun(d)
            return Outcome(jobdir, "nospace", path=str(err.filename or d),
                           reason=err.strerror or str(err), took_over=took_over)
        free = shutil.disk_usage(d).free
        if res["status"] != "ok" and free < room:
            _unrun(d)
            return Outcome(jobdir, "nospace", path=str(d), took_over=took_over,
                           reason=f"failed with {free / 1e6:.2f} MB free on its file system "
                           f"({res.get('failure_reason')})")
    return Outcome(jobdir, str(res["status"]), res.get("wall_time"), took_over=took_over)


def _unrun(jobdir: Path) -> None:
    """Put a job directory back as prepared: its inputs and setup.json, nothing else."""
    keep = {*INPUT_FILES, *OPTIONAL_INPUT_FILES, SETUP_FILE, CLAIM_FILE}
    for p in Path(jobdir).iterdir():
        if p.name in keep or p.name.startswith(f".{CLAIM_FILE}."):
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)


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
    stale_after: float = claims.STALE_AFTER,
    on_takeover: Callable[[str, dict[str, Any]], None] | None = None,
) -> CampaignSummary:
    """Prepare every job in ``out`` and run those not finished yet.

    Each job is claimed before it runs (:mod:`comparison.claims`), so several
    campaigns on one directory split its jobs: a job a live writer holds is skipped, and
    looked at again when this writer's own jobs are done (taken over if its writer is
    gone by then); a job another writer finished meanwhile is left as it is. When a job
    cannot be written for a full disk, no further job is started.
    """
    options = options or RunOptions()
    dirs = [d for _, d, _ in prepare(jobs, out)]
    todo = pending(dirs, retry_failed)
    seen = {d.name: fingerprint(d) for d in todo}
    model = modelled_costs(jobs, out)
    room = disk_needs(jobs, out)
    # longest first (by the cost model), so parallel workers finish together; ties by id
    rank = {name: i for i, name in
            enumerate(cost.longest_first({d.name: model.jobs[d.name] for d in todo}))}
    todo.sort(key=lambda d: rank[d.name])
    bar = _progress(model.remaining_units(d.name for d in todo), len(todo), progress)
    writer = claims.this_writer()
    counts = {"ok": 0, "failed": 0, "elsewhere": 0}
    held: dict[str, dict[str, Any]] = {}
    taken: dict[str, dict[str, Any]] = {}
    not_run: dict[str, str] = {}
    lost: dict[str, str] = {}
    settled: set[str] = set()

    def task(d: Path) -> tuple[Any, ...]:
        return (str(d), options, writer, stale_after, seen[d.name], room.get(d.name, 0.0))

    def done(outcome: Outcome) -> None:
        name = Path(outcome.jobdir).name
        held.pop(name, None)
        if outcome.took_over:
            taken[name] = outcome.took_over
            if on_takeover:
                on_takeover(name, outcome.took_over)
        if outcome.status == "held":
            held[name] = outcome.claim or {}
            return
        if outcome.status == "nospace":
            not_run[name] = f"{outcome.path}: {outcome.reason}"
            return
        if outcome.status == "lost":
            lost[name] = outcome.reason or ""
            return
        counts[outcome.status if outcome.status in counts else "failed"] += 1
        step = progress_units(model.jobs[name])
        key = model.settle_of.get(name)
        if key in model.settles and key not in settled:  # its bed is settled by now
            settled.add(key)
            step += progress_units(model.settles[key])
        bar.set_postfix_str(_postfix(sum(counts.values()), len(todo), counts["ok"],
                                     counts["failed"]), refresh=False)
        bar.update(step)
        if on_done and outcome.status != "elsewhere":
            on_done(outcome.jobdir, outcome.status)

    def again() -> list[Path]:
        """Held jobs to try once more now: not held by a live writer any longer, and
        not finished by it (those count as finished elsewhere). None after a full disk."""
        if not_run:
            return []
        retry = []
        for name in sorted(held, key=lambda n: rank[n]):
            d = out / name
            if fingerprint(d) != seen[name]:
                done(Outcome(str(d), "elsewhere"))
                continue
            claim = claims.read_claim(d)
            if claim is None or claims.gone(claim) is not None:
                retry.append(d)
            else:  # held still, maybe by another writer now (one that took it over)
                held[name] = claim.as_dict()
        return retry

    def stop() -> bool:
        return bool(not_run)

    try:
        if executor == "local":
            _run_local(todo, workers, task, done, again, stop)
        elif executor == "dask":
            _run_dask(todo, workers, scheduler, task, done, again, stop)
        else:
            raise ValueError(f"unknown executor {executor!r}; allowed: local, dask")
    finally:
        bar.close()
    if not_run:  # the jobs not started after a full disk
        for d in todo:
            if d.name not in not_run and d.name not in held and fingerprint(d) == seen[d.name] \
                    and claims.read_claim(d) is None:
                not_run[d.name] = "not started: the disk is full"
    return CampaignSummary(len(dirs), len(dirs) - len(todo), counts["ok"] + counts["failed"],
                           counts["ok"], counts["failed"], counts["elsewhere"], held, taken,
                           not_run, lost)


def disk_needs(jobs: list[Job], out: Path) -> dict[str, float]:
    """Bytes each of ``jobs`` needs in ``out`` by the cost model (:func:`cost.disk_bytes`)."""
    return cost.disk_bytes(jobs, cost.disk_rates_from(out / j.job_id for j in jobs))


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

    def remaining_units(self, job_ids: Iterable[str]) -> int:
        """:meth:`remaining` in whole :func:`progress_units`: the progress bar's total, which
        the units of the jobs and their settling runs add up to exactly (float seconds
        summed in another order overshoot it by rounding)."""
        job_ids = list(job_ids)
        keys = {self.settle_of[j] for j in job_ids if j in self.settle_of} & set(self.settles)
        return (sum(progress_units(self.jobs[j]) for j in job_ids)
                + sum(progress_units(self.settles[k]) for k in keys))


def progress_units(seconds: float) -> int:
    """Modelled CPU seconds as the progress bar counts them: whole milliseconds, at least 1."""
    return max(1, round(1000.0 * seconds))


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


def _progress(total: int, n_jobs: int, enabled: bool) -> Any:
    """A bar over modelled CPU milliseconds (:func:`progress_units`): its ETA is remaining
    modelled cost / observed rate, and it ends at exactly its total."""
    from tqdm import tqdm

    return tqdm(total=total, disable=not enabled, file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1, bar_format="{l_bar}{bar}| [{elapsed}<{remaining}{postfix}]",
                postfix=_postfix(0, n_jobs, 0, 0))


def _run_local(todo: list[Path], workers: int, task: Callable[[Path], tuple[Any, ...]],
               done: Callable[[Outcome], None], again: Callable[[], list[Path]],
               stop: Callable[[], bool]) -> None:
    if not todo:
        return
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {pool.submit(_run_one, *task(d)): d for d in todo}
        try:
            remaining = set(futures)
            while remaining:
                finished, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                for fut in finished:
                    d = futures[fut]
                    if fut.cancelled():
                        continue
                    try:
                        outcome = fut.result()
                    except Exception as err:  # a worker died: record, go on
                        _record_crash(d, err)
                        outcome = Outcome(str(d), "failed")
                    done(outcome)
                if stop():
                    for fut in remaining:
                        fut.cancel()
                if not remaining:
                    for d in again():
                        fut = pool.submit(_run_one, *task(d))
                        futures[fut] = d
                        remaining.add(fut)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _run_dask(todo: list[Path], workers: int, scheduler: str | None,
              task: Callable[[Path], tuple[Any, ...]], done: Callable[[Outcome], None],
              again: Callable[[], list[Path]], stop: Callable[[], bool]) -> None:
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
        def submit(d: Path, attempt: int) -> Any:
            return client.submit(_run_one, *task(d), pure=False,
                                 key=f"job-{d.name}-{claims.this_writer()}-{attempt}")

        futures = {submit(d, 0): d for d in todo}
        queue = as_completed(list(futures))
        in_flight, attempt = len(futures), 0
        for fut in queue:
            in_flight -= 1
            d = futures[fut]
            if fut.cancelled():
                continue
            try:
                outcome = fut.result()
            except Exception as err:
                _record_crash(d, err)
                outcome = Outcome(str(d), "failed")
            done(outcome)
            if stop():
                client.cancel([f for f in futures if not f.done()])
            if in_flight == 0:
                attempt += 1
                for d in again():
                    fut = submit(d, attempt)
                    futures[fut] = d
                    queue.add(fut)
                    in_flight += 1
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
    claim = claims.read_claim(jobdir)  # the dead worker's claim, if it left one
    if claim is not None and claims.gone(claim) is not None:
        claims.claim_path(jobdir).unlink(missing_ok=True)
