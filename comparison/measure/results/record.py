"""A job's ``results.json``: the keys every record has, and the one record of a failed job.

:func:`failed_results` is the failure record of every path that ends a job without
measurements (:func:`comparison.backends.run_job`, yade-batch's
:func:`comparison.campaigns.batch.batch_results`, a worker that crashed in a campaign):
every key of :data:`RESULT_KEYS`, status ``failed`` and the reason, and what is known
of the job filled in. :func:`results_or_failure` tells a failed run from a measured one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from comparison.config.errors import ReadError, SimulationFailed
from comparison.layout import RAW_DIR, RAW_TIMESERIES, TIMESERIES_FILE
from comparison.measure import stability
from comparison.measure.results import limit as timestep_limit
from comparison.measure.results import strength as strength_metrics
from comparison.measure.results.settling import read_settling, settled_setup, settling_results

#: Keys every results.json has, whatever the status.
RESULT_KEYS = (
    "status", "failure_reason", "job_id", "simulator", "simulator_version", "law",
    "friction_cap", "max_punch_force", "eliminated_contacts_percent", "contacts_t1",
    "contacts_t2", "porosity_initial", "porosity_final", *(
        # the other porosity definitions and the compact's envelope
        "porosity_compact", "compact_height", "compact_radius", "compact_particles",
        "porosity_nominal_initial", "porosity_nominal_final",
        "porosity_nominal_retraction", "porosity_nominal_compact", "porosity_factory"),
    "particles_lost",
    "kinetic_energy_final", "wall_time", "n_steps", "steps_per_second",
    *stability.RESULT_KEYS, *timestep_limit.RESULT_KEYS,
    "settling_until", "settling_time_taken", "settling_steps", "settling_at_rest",
    "settling_kinetic_energy", "settling_kinetic_energy_threshold",
    *strength_metrics.RESULT_KEYS, *stability.STRENGTH_RESULT_KEYS,
)


def stability_of(jobdir: Path, setup: dict[str, Any]) -> dict[str, Any]:
    """The stability keys of a job, evaluated from its timeseries (None if absent)."""
    raw = jobdir / RAW_DIR / RAW_TIMESERIES
    try:
        setup = settled_setup(jobdir, setup)  # stages after the real settling
    except (OSError, ValueError, KeyError):
        pass
    for path in (raw, jobdir / TIMESERIES_FILE):  # raw: exact, as measure reads it
        try:
            return stability.of_timeseries(pd.read_csv(path), setup).as_dict()
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, KeyError,
                ValueError, StopIteration):
            continue  # no usable series here: the keys stay None
    return dict.fromkeys(stability.RESULT_KEYS)


def failed_results(jobdir: Path, setup: dict[str, Any] | None, reason: str, *,
                   info: Mapping[str, Any] | None = None,
                   log: str | Path | None = None) -> dict[str, Any]:
    """The results.json of a failed job: every key present, measurements None.

    ``setup`` gives the job's id, simulator, law and friction cap (None: its setup.json
    could not be read; the record names the directory, simulator and law "unknown").
    ``info``: the run info as far as the run got (its numbers and strings; a non-finite
    ``wall_time`` or ``n_steps`` is None). From what the run left in ``jobdir``: whether
    it went unstable before it failed, and how its settling ended. ``log``: the
    simulator's log, relative to ``jobdir`` when it lies inside.
    """
    jobdir = Path(jobdir)
    out: dict[str, Any] = dict.fromkeys(RESULT_KEYS)
    out.update(status="failed", failure_reason=reason)
    if setup is None:
        out.update(job_id=jobdir.name, simulator="unknown", law="unknown")
        return out
    spec = setup["spec"]
    out.update(job_id=setup["job_id"], simulator=spec["simulator"], law=spec["law"],
               friction_cap=spec["friction_cap"])
    info = info or {}
    out.update({k: v for k, v in info.items() if isinstance(v, str | int | float)})
    out.update(stability_of(jobdir, setup))  # whether it went unstable before failing
    try:
        out.update(settling_results(read_settling(jobdir)))
    except (OSError, ValueError):
        pass  # no usable settling record: the keys stay None
    if log:
        out["log"] = str(Path(log).relative_to(jobdir)) if Path(log).is_relative_to(jobdir) \
            else str(log)
    for key in ("wall_time", "n_steps"):
        value = info.get(key)
        if isinstance(value, float) and not math.isfinite(value):
            out[key] = None
    return out


def results_or_failure(jobdir: Path, setup: dict[str, Any], info: Mapping[str, Any],
                       run: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """``run()``'s results, or the failure record when the run failed.

    A run fails when its simulator did (:class:`SimulationFailed`: its reason and log)
    or what it left cannot be used (a :class:`ReadError`, ``ValueError``, ``KeyError``
    or ``OSError`` while reading or measuring it). ``info`` is the run info as far as
    ``run`` filled it in.
    """
    try:
        return run()
    except SimulationFailed as err:
        return failed_results(jobdir, setup, err.reason, info=info, log=err.log)
    except (ReadError, ValueError, KeyError, OSError) as err:
        return failed_results(jobdir, setup, f"unusable output: {type(err).__name__}: {err}",
                              info=info)
