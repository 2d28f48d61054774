"""Simulator backends for die-compaction jobs, and the one way to run a job.

A backend is a module ``comparison.backends.<simulator>`` with one function::

    run(jobdir: Path, setup: dict, options: RunOptions) -> dict

It runs its simulator inside ``jobdir`` from the prepared inputs
(``particles.txt`` or ``options.initial_state``, the STL files, ``setup.json``
already loaded as ``setup``), leaves the raw output described in
:mod:`comparison.results` under ``jobdir/raw/`` and a log under
``jobdir/<simulator>.log``, and returns the *run info*: at least
``simulator_version``, ``wall_time`` [s] and ``n_steps``. It raises
:class:`comparison.errors.SimulationFailed` with a reason when the simulator
crashes, times out or produces nothing usable. Backends hold no state.

:func:`run_job` wraps a backend: it records a failure with its reason in
``results.json`` (status "failed"), keeps the log, and never raises for a
failing simulation, so one job cannot take others down.
"""

from __future__ import annotations

import importlib
import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from comparison import results
from comparison.errors import InputError, ReadError, SimulationFailed
from comparison.io import write_json_atomic

Mode = Literal["full", "settle", "from_settled"]
#: The settled state a "settle" run leaves (columns: id radius density material
#: x y z vx vy vz wx wy wz) and a "from_settled" run starts from.
SETTLED_FILE = "settled.csv"


@dataclass(frozen=True)
class RunOptions:
    """How to run a job (not part of its identity).

    ``mode``: ``full`` settles from ``particles.txt`` then runs the process;
    ``settle`` runs only the settling stage and writes ``raw/settled.csv``;
    ``from_settled`` starts from ``initial_state`` at t = settling_time and runs
    compaction, retraction, matrix removal and rest.
    """

    timeout: float = 6 * 3600.0
    threads: int = 1
    vtk: bool = False
    mode: Mode = "full"
    initial_state: Path | None = None


def backend(simulator: str) -> Any:
    """The backend module of ``simulator``."""
    if simulator not in ("yade", "liggghts"):
        raise InputError(f"unknown simulator {simulator!r}; allowed: yade, liggghts")
    return importlib.import_module(f"comparison.backends.{simulator}")


def load_setup(jobdir: Path) -> dict[str, Any]:
    """A prepared job's setup.json; InputError when the directory is not a job."""
    path = Path(jobdir) / "setup.json"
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
    n0 = setup["derived"]["n_particles"]
    before = ts[ts["time"] < setup["derived"]["matrix_removal_time"] - 1e-12]
    short = before[before["n_particles"] < n0]
    if len(short):
        row = short.iloc[0]
        raise SimulationFailed(
            f"{n0 - int(row['n_particles'])} particles escaped the die before matrix "
            f"removal (t = {row['time']:.4g} s)"
        )


def run_job(jobdir: Path, options: RunOptions | None = None) -> dict[str, Any]:
    """Run one prepared job; always leaves a results.json and returns it."""
    jobdir = Path(jobdir)
    options = options or RunOptions()
    setup = load_setup(jobdir)
    spec = setup["spec"]
    sim = spec["simulator"]
    raw = jobdir / results.RAW_DIR
    if raw.exists():
        shutil.rmtree(raw)
    raw.mkdir()
    started = time.time()
    info: dict[str, Any] = {}
    try:
        info = backend(sim).run(jobdir, setup, options)
        check_escapes(jobdir, setup)
        res = results.measure(jobdir, setup, info)
    except SimulationFailed as err:
        res = _failure(jobdir, setup, err.reason, info, err.log)
    except (ReadError, ValueError, KeyError, OSError) as err:
        res = _failure(jobdir, setup, f"unusable output: {type(err).__name__}: {err}", info,
                       None)
    res.update(started=started, finished=time.time())
    write_json_atomic(jobdir / results.RESULTS_FILE, res)
    return res


def _failure(jobdir: Path, setup: dict[str, Any], reason: str, info: dict[str, Any],
             log: str | None) -> dict[str, Any]:
    spec = setup["spec"]
    extra = {k: v for k, v in info.items() if isinstance(v, str | int | float)}
    res = results.failed_results(setup["job_id"], spec["simulator"], spec["law"], reason,
                                 friction_cap=spec["friction_cap"], **extra)
    if log:
        res["log"] = str(Path(log).relative_to(jobdir)) if Path(log).is_relative_to(jobdir) \
            else str(log)
    for key in ("wall_time", "n_steps"):
        value = info.get(key)
        if isinstance(value, float) and not math.isfinite(value):
            res[key] = None
    return res
