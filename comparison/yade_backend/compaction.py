"""The YADE backend (harness side): runs ``yade_scripts/compaction.py`` on a prepared job.

:func:`run` follows the backend contract of :mod:`comparison.backends`, as
:mod:`comparison.liggghts.compaction` does for LIGGGHTS: it runs ``yade -n -j THREADS
-x yade_scripts/compaction.py JOBDIR --mode MODE [--initial-state FILE] [--vtk]``
through :func:`comparison.simulators.run_yade` inside the job directory (log
``JOBDIR/yade.log``), checks that the raw output of :mod:`comparison.measure.results`
is there, and returns the run info. Everything the scene needs is in the job
directory; this module decides nothing about physics. The script's own account of the
run (``raw/yade_run.json``: steps, loop wall time, engine timings, collider and
callback statistics) is merged into the run info with a ``yade_`` prefix.

Failures raise :class:`comparison.config.errors.SimulationFailed` with the reason
(:func:`comparison.yade.exits.failure_reason`) and the log: a nonzero exit (the
script's ``[compaction] ERROR`` line or the last Python exception of the log is
quoted), a timeout, a non-finite state (the script exits
:data:`comparison.formats.EXIT_NAN`), or missing output files.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from comparison import simulators
from comparison.config.errors import SimulationFailed
from comparison.layout import SETTLED_FILE, SETTLING_FILE, snapshot_file
from comparison.layout import YADE_LOG_FILE as LOG_FILE
from comparison.layout import YADE_RUN_FILE as RUN_FILE
from comparison.measure import results
from comparison.yade.exits import failure_reason

#: The YADE-side script.
SCRIPT = simulators.YADE_SCRIPTS / "compaction.py"


def command_args(jobdir: Path, options: Any) -> list[str]:
    """Arguments after ``yade -n -j N -x compaction.py``."""
    args = [str(Path(jobdir).resolve()), "--mode", options.mode]
    if options.mode == "from_settled":
        if options.initial_state is None:
            raise SimulationFailed("mode from_settled needs options.initial_state")
        args += ["--initial-state", str(Path(options.initial_state).resolve())]
    if options.vtk:
        args.append("--vtk")
    return args


def expected_outputs(mode: str) -> list[str]:
    """Raw files (relative to the job directory) a successful run leaves."""
    raw = results.RAW_DIR
    files = [f"{raw}/{results.RAW_TIMESERIES}", f"{raw}/{RUN_FILE}", f"{raw}/{SETTLING_FILE}"]
    if mode == "settle":
        files.append(f"{raw}/{SETTLED_FILE}")
        files.append(f"{raw}/{snapshot_file('compaction_start')}")
    else:
        files += [f"{raw}/{snapshot_file(name)}" for name in results.SNAPSHOTS]
    return files


def run(jobdir: Path, setup: dict[str, Any], options: Any) -> dict[str, Any]:
    """Run one job in YADE; returns the run info (see :mod:`comparison.backends`)."""
    jobdir = Path(jobdir)
    log = jobdir / LOG_FILE
    (jobdir / results.RAW_DIR).mkdir(exist_ok=True)
    version = simulators.version("yade")
    outcome = simulators.run_yade(
        SCRIPT,
        command_args(jobdir, options),
        jobdir,
        log=log,
        timeout=options.timeout,
        threads=options.threads,
    )
    if outcome.returncode != 0:
        raise SimulationFailed(failure_reason(log, outcome.returncode), log=str(log))
    missing = [f for f in expected_outputs(options.mode) if not (jobdir / f).is_file()]
    if missing:
        raise SimulationFailed(f"yade finished but left no {', '.join(missing)}", log=str(log))
    run_file = jobdir / results.RAW_DIR / RUN_FILE
    inner = json.loads(run_file.read_text())
    info: dict[str, Any] = {
        "simulator_version": version,
        "wall_time": outcome.wall_time,
        "n_steps": int(inner["n_steps"]),
        "threads": options.threads,
        "mode": options.mode,
        "log": str(log),
    }
    for key in (
        "loop_wall_time",
        "steps_per_second",
        "verlet_dist",
        "n_interactions_last",
        "n_real_interactions_last",
    ):
        info[f"yade_{key}"] = inner.get(key)
    info["yade_particles_out_of_box"] = len(inner.get("particles_out_of_box") or [])
    info["yade_surfaces"] = inner.get("surfaces")
    info["settling"] = inner.get("settling")  # how settling ended (also raw/settling.json)
    cb = inner.get("callback") or {}
    info["yade_callback_seconds"] = cb.get("seconds")
    return info
