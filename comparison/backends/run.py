"""The one way to run a job: :func:`run_job`, and the provenance it records.

:func:`run_job` wraps a backend (:mod:`comparison.backends.contract`): it settles the
bed first where the job's creation protocol says so (:mod:`comparison.backends.settling`),
records a failure with its reason in ``results.json`` (status "failed"), keeps the log,
and never raises for a failing simulation, so one job cannot take others down.
"""

from __future__ import annotations

import dataclasses
import datetime
import shutil
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from comparison.backends.contract import RunOptions, backend, load_setup
from comparison.backends.settling import settle_bed, settle_location
from comparison.config.errors import SimulationFailed
from comparison.config.sections import spec_process
from comparison.io import content_id
from comparison.measure import results
from comparison.simulators import git_commit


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
