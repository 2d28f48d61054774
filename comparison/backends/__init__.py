"""Simulator backends for die-compaction jobs, and the one way to run a job.

A backend is a module (:data:`BACKENDS`: ``comparison.liggghts.compaction``,
``comparison.yade.compaction``) satisfying :class:`Backend`, one function::

    run(jobdir: Path, setup: dict, options: RunOptions) -> dict

It executes the job's step plan (``setup.json``'s ``derived.step_plan``,
:mod:`comparison.inputs.stepplan`) and runs its simulator inside ``jobdir`` from the prepared inputs
(``particles.txt`` or ``options.initial_state``, the STL files, ``setup.json``
already loaded as ``setup``), leaves the raw output described in
:mod:`comparison.measure.results` under ``jobdir/raw/`` and a log under
``jobdir/<simulator>.log``, and returns the *run info*: at least
``simulator_version``, ``wall_time`` [s] and ``n_steps``. It raises
:class:`comparison.config.errors.SimulationFailed` with a reason when the simulator
crashes, times out or produces nothing usable. Backends hold no state.

:func:`run_job` wraps a backend: it records a failure with its reason in
``results.json`` (status "failed"), keeps the log, and never raises for a
failing simulation, so one job cannot take others down.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import fcntl
import functools
import importlib
import json
import shutil
import socket
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from comparison.campaigns.claims import STALE_AFTER
from comparison.config.errors import InputError, SimulationFailed
from comparison.config.sections import spec_process
from comparison.formats import Mode
from comparison.io import content_id, write_json_atomic
from comparison.layout import INPUT_FILES, SETTLED_FILE, SETUP_FILE
from comparison.measure import results
from comparison.simulators import JOB_TIMEOUT

#: Where a campaign keeps its shared settling runs: ``<jobs dir>/_settled/<settle_key>/``.
SHARED_SETTLE_DIR = "_settled"
#: A settling run's outcome in its directory: status (ok/failed), simulator, wall_time [s].
SETTLE_STATUS_FILE = "settle-status.json"


@dataclass(frozen=True)
class RunOptions:
    """How to run a job (not part of its identity).

    ``mode``: ``full`` settles from ``particles.txt`` then runs the process;
    ``settle`` runs only the settling stage and writes ``raw/settled.csv``;
    ``from_settled`` starts from ``initial_state`` where its settling ended (the
    ``settling.json`` beside it; the planned end of settling without one) and runs
    compaction, retraction, matrix removal and rest.
    """

    timeout: float = JOB_TIMEOUT
    threads: int = 1
    vtk: bool = False
    mode: Mode = "full"
    initial_state: Path | None = None
    #: Seconds without a heartbeat after which a claim on a shared bed is taken over.
    stale_after: float = STALE_AFTER


@runtime_checkable
class Backend(Protocol):
    """The backend contract (module doc): what :func:`run_job` calls on a simulator."""

    def run(self, jobdir: Path, setup: dict[str, Any], options: RunOptions) -> dict[str, Any]:
        """Run the prepared job in ``jobdir``; leave raw/ output; return the run info."""
        ...


#: The backend module of each simulator.
BACKENDS = {"liggghts": "comparison.liggghts.compaction", "yade": "comparison.yade.compaction"}


def backend(simulator: str) -> Backend:
    """The backend module of ``simulator``."""
    if simulator not in BACKENDS:
        raise InputError(f"unknown simulator {simulator!r}; allowed: {', '.join(BACKENDS)}")
    module = importlib.import_module(BACKENDS[simulator])
    if not isinstance(module, Backend):
        raise TypeError(f"{module.__name__} does not satisfy the Backend contract")
    return module


def load_setup(jobdir: Path) -> dict[str, Any]:
    """A prepared job's setup.json; InputError when the directory is not a job."""
    path = Path(jobdir) / SETUP_FILE
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("not a prepared job directory (no setup.json)", file=str(jobdir),
                         fix="run `cohesion-study prepare STUDY --out DIR` first") from None
    except json.JSONDecodeError as err:
        raise InputError(f"setup.json is not valid JSON: {err}", file=str(path)) from None


def check_escapes(jobdir: Path, setup: dict[str, Any]) -> None:
    """Fail when particles left the die before the matrix was removed."""
    import pandas as pd

    ts = pd.read_csv(jobdir / results.RAW_DIR / results.RAW_TIMESERIES)
    setup = results.settled_setup(jobdir, setup)  # matrix removal after the real settling
    n0 = setup["derived"]["n_particles"]
    before = ts[ts["time"] < setup["derived"]["matrix_removal_time"] - 1e-12]
    short = before[before["n_particles"] < n0]
    if len(short):
        row = short.iloc[0]
        raise SimulationFailed(
            f"{n0 - int(row['n_particles'])} particles escaped the die before matrix "
            f"removal (t = {row['time']:.4g} s)"
        )


def run_job(jobdir: Path, options: RunOptions | None = None,
            before_write: Callable[[], None] | None = None) -> dict[str, Any]:
    """Run one prepared job; always leaves a results.json and returns it.

    ``before_write`` is called just before results.json is written; it may raise to
    keep the record from being written (a campaign whose claim on the job was lost).

    The creation protocol of the job's process decides how the bed is settled:
    ``per-simulator`` with ``settling_cohesion`` runs the whole process in one
    go; without ``settling_cohesion`` it settles without cohesion first (in
    ``jobdir/settle/``), then compacts from that state with the law on;
    ``shared`` settles once per bed in ``settle_simulator`` (cached in
    ``<jobs dir>/_settled/<hash>/``, shared by every job that starts from the
    same bed) and compacts from it.
    """
    jobdir = Path(jobdir).resolve()  # simulators run inside it: no relative paths
    options = options or RunOptions()
    setup = load_setup(jobdir)
    spec = setup["spec"]
    sim = spec["simulator"]
    raw = jobdir / results.RAW_DIR
    if options.mode == "settle":
        raise ValueError("run_job runs whole jobs; settle a bed with settle_bed()")
    if options.initial_state is not None and Path(options.initial_state).resolve() \
            .is_relative_to(raw.resolve()):
        raise ValueError("the initial state must not lie in the job's raw/ directory")
    if raw.exists():
        shutil.rmtree(raw)
    raw.mkdir()
    started = time.time()
    info: dict[str, Any] = {}  # the run info, as far as the run gets

    def measured() -> dict[str, Any]:
        run_options, settle_info = _settled_start(jobdir, setup, options)
        info.update(backend(sim).run(jobdir, setup, run_options))
        info.update(settle_info)
        check_escapes(jobdir, setup)
        return results.measure(jobdir, setup, info)

    res = results.results_or_failure(jobdir, setup, info, measured)
    # what the backend reports (the mode it really ran, its threads) wins
    res.update({k: v for k, v in provenance(setup, options, started, time.time()).items()
                if res.get(k) is None})
    from comparison.integrity import write_results

    if before_write is not None:
        before_write()
    write_results(jobdir, res)  # sealed: reproduce and run check its digest
    return res


def provenance(setup: dict[str, Any], options: RunOptions, started: float,
               finished: float) -> dict[str, Any]:
    """Where, when and with what a job ran."""
    from comparison import __version__

    return {
        "setup_hash": content_id(setup["spec"]),  # re-hashed, not copied from job_id
        "package_version": __version__,
        "git_commit": git_commit(),
        "host": socket.gethostname(),
        "threads": options.threads,
        "mode": options.mode,
        "creation": spec_process(setup["spec"])["creation"],
        "started": _iso(started),
        "finished": _iso(finished),
    }


@functools.cache
def git_commit() -> str | None:
    """Commit of the package's checkout (``+dirty`` when modified), None outside git."""
    from comparison.simulators import PACKAGE_PARENT

    try:
        head = subprocess.run(["git", "-C", str(PACKAGE_PARENT), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=10)
        if head.returncode != 0:
            return None
        # --no-optional-locks: concurrent writers (and a status killed by the timeout)
        # must not take, or leave behind, the checkout's index.lock
        dirty = subprocess.run(["git", "--no-optional-locks", "-C", str(PACKAGE_PARENT),
                                "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True,
                               timeout=10)
        return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _iso(t: float) -> str:
    return datetime.datetime.fromtimestamp(t, datetime.UTC).isoformat(timespec="seconds")


def _settled_start(jobdir: Path, setup: dict[str, Any],
                   options: RunOptions) -> tuple[RunOptions, dict[str, Any]]:
    """Options for the job's own run, settling the bed first where the protocol says so."""
    if options.mode != "full":
        return options, {}
    where = settle_location(jobdir, setup)
    if where is None:
        return options, {}
    settle_dir, settle_sim = where
    state, seconds = settle_bed(jobdir, setup, settle_dir, settle_sim, options)
    return (dataclasses.replace(options, mode="from_settled", initial_state=state),
            {"settled_by": settle_sim, "settle_dir": str(settle_dir),
             "settle_wall_time": seconds})


def settle_location(jobdir: Path, setup: dict[str, Any]) -> tuple[Path, str] | None:
    """Where the job's bed is settled apart from its compaction, and by which simulator:
    ``<jobs dir>/_settled/<hash>/`` (``creation: shared``) or ``jobdir/settle/``
    (per-simulator without ``settling_cohesion``); None when the job settles and
    compacts in one run."""
    process = spec_process(setup["spec"])
    if process["creation"] == "per-simulator" and process["settling_cohesion"]:
        return None
    if process["creation"] == "shared":
        return (jobdir.parent / SHARED_SETTLE_DIR / settle_key(setup),
                process["settle_simulator"])
    return jobdir / "settle", setup["spec"]["simulator"]


def settle_spec(setup: dict[str, Any], simulator: str) -> dict[str, Any]:
    """The spec of the settling run: what the bed depends on, nothing else."""
    spec = dict(setup["spec"])
    if not spec_process(spec)["settling_cohesion"]:
        spec["law"], spec["friction_cap"] = "none", "hertz"
    spec["simulator"] = simulator
    for label in ("setup_id", "punch_speed"):
        spec.pop(label, None)
    return spec


def settle_key(setup: dict[str, Any]) -> str:
    """Content hash of the shared settling run."""
    return content_id(settle_spec(setup, spec_process(setup["spec"])["settle_simulator"]))


@contextlib.contextmanager
def _bed_claim(settle_dir: Path, options: RunOptions) -> Iterator[None]:
    """Hold the shared bed's claim, waiting (up to the job's timeout) while a live writer
    settles it; a gone writer's claim is taken over."""
    from comparison.campaigns import claims

    deadline = time.monotonic() + options.timeout
    while True:
        got = claims.try_claim(settle_dir, claims.this_writer(), options.stale_after)
        if isinstance(got, claims.Holder):
            break
        if time.monotonic() > deadline:
            raise SimulationFailed(f"settling: the bed {settle_dir} has been held by "
                                   f"{got.describe()} for over {options.timeout:g} s")
        time.sleep(1.0)  # another writer settles this bed: its result is ours then
    with got:
        yield


def settle_bed(jobdir: Path, setup: dict[str, Any], settle_dir: Path, simulator: str,
               options: RunOptions) -> tuple[Path, float]:
    """Settle the job's bed in ``settle_dir`` (once, under a lock); returns the state file."""
    settle_dir.mkdir(parents=True, exist_ok=True)
    state = settle_dir / results.RAW_DIR / SETTLED_FILE
    status_file = settle_dir / SETTLE_STATUS_FILE
    # a claim (comparison.campaigns.claims) keeps writers on other hosts off the bed, where
    # flock may not reach (NFS); the flock beside it serialises this host's processes
    with _bed_claim(settle_dir, options), open(settle_dir / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if status_file.exists():
            status = json.loads(status_file.read_text())
            if status["status"] == "ok" and state.exists():
                return state, 0.0
            if status["status"] == "failed":
                raise SimulationFailed(f"settling failed: {status['reason']}",
                                       log=status.get("log"))
        spec = settle_spec(setup, simulator)
        settle_setup = {**setup, "spec": {**setup["spec"], **spec}}
        for name in INPUT_FILES:
            shutil.copyfile(jobdir / name, settle_dir / name)
        write_json_atomic(settle_dir / SETUP_FILE, settle_setup)
        raw = settle_dir / results.RAW_DIR
        if raw.exists():
            shutil.rmtree(raw)
        raw.mkdir()
        t0 = time.perf_counter()
        try:
            backend(simulator).run(settle_dir, settle_setup,
                                   dataclasses.replace(options, mode="settle", vtk=False))
            if not state.exists():
                raise SimulationFailed(f"{simulator} settling left no {SETTLED_FILE}")
        except SimulationFailed as err:
            write_json_atomic(status_file, {"status": "failed", "reason": err.reason,
                                            "log": err.log})
            raise SimulationFailed(f"settling failed: {err.reason}", log=err.log) from None
        seconds = time.perf_counter() - t0
        # how the bed's settling ended (raw/settling.json beside the state): every job
        # compacting this bed starts from that step (the backends read it in from_settled)
        record = results.read_settling(settle_dir)
        write_json_atomic(status_file, {"status": "ok", "simulator": simulator,
                                        "wall_time": seconds, "settling": record})
        return state, seconds
