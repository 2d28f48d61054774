"""The shared-settling cache: where a job's bed is settled apart, once per bed.

A job whose creation protocol settles the bed apart from its compaction
(``creation: shared``, or ``per-simulator`` without ``settling_cohesion``) has it
settled by :func:`settle_bed` in the directory :func:`settle_location` names: a
campaign's ``<jobs dir>/_settled/<settle_key>/`` (shared by every job that starts from
the same bed, under a lock) or the job's own ``settle/``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from comparison.backends.contract import RunOptions, backend
from comparison.config.errors import SimulationFailed
from comparison.config.sections import spec_process
from comparison.io import content_id, write_json_atomic
from comparison.layout import SETTLED_FILE, SETUP_FILE, input_files
from comparison.measure import results

#: Where a campaign keeps its shared settling runs: ``<jobs dir>/_settled/<settle_key>/``.
SHARED_SETTLE_DIR = "_settled"
#: A settling run's outcome in its directory: status (ok/failed), simulator, wall_time [s].
SETTLE_STATUS_FILE = "settle-status.json"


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
    from comparison import claims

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
    # a claim (comparison.claims) keeps writers on other hosts off the bed, where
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
        for name in input_files(setup):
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
