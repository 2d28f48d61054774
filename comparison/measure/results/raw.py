"""A run's raw output, one form for both simulators, and :func:`measure`, which turns it
into ``results.json`` and ``timeseries.csv``.

A backend runs its simulator and leaves *raw output* in the job directory in
this simulator-independent form (written by the YADE script / parsed from the
LIGGGHTS dumps by the backend):

``raw/timeseries.csv``
    one row per save interval: ``time`` [s], ``punch_z`` (upper punch face
    height) [m], ``punch_force`` (z force the particles exert on the upper
    punch, positive pushing it up) [N], ``lower_punch_force`` [N] (same sign
    convention, positive pushing it down), ``kinetic_energy`` [J] (translational
    + rotational, particles; the parts as ``kinetic_energy_translational`` and
    ``kinetic_energy_rotational``), ``n_particles`` (particles still in the domain),
    ``n_contacts`` (particle–particle contacts) and ``bed_top`` (highest sphere top) [m].
``raw/snapshot_<name>.csv``
    particle state at the named instants (:data:`SNAPSHOTS`), columns
    ``id, radius, x, y, z, vx, vy, vz``.

:func:`measure` turns that into ``results.json`` and ``timeseries.csv``
(written atomically), for both simulators alike: the metrics of
:mod:`comparison.measure.results.spheres` (porosity, contacts, the compact, particles
lost), the stability keys of :mod:`comparison.measure.stability`
(:func:`comparison.measure.stability.of_timeseries`, from the timeseries alone: existing
job directories can be re-evaluated) and how settling ended
(:mod:`comparison.measure.results.settling`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison.formats import (
    PARTICLE_COLUMNS,
    SNAPSHOT_COLUMNS,
    SNAPSHOTS,
    TIMESERIES_COLUMNS,
    TIMESERIES_OPTIONAL,
)
from comparison.io import write_text_atomic
from comparison.layout import (
    PARTICLE_FILE,
    RAW_DIR,
    RAW_TIMESERIES,
    STRENGTH_FILE,
    STRENGTH_STATES,
    TIMESERIES_FILE,
    snapshot_file,
)
from comparison.measure import stability
from comparison.measure.results import limit as timestep_limit
from comparison.measure.results import strength as test_metrics
from comparison.measure.results.settling import read_settling, settled_setup, settling_results
from comparison.measure.results.spheres import (
    bed_top,
    compact_envelope,
    count_contacts,
    eliminated_percent,
    nominal_porosity,
    particles_lost,
    porosity,
    sphere_volume,
)


def snapshot_path(jobdir: Path, name: str) -> Path:
    """Where a backend writes snapshot ``name``."""
    if name not in SNAPSHOTS:
        raise ValueError(f"unknown snapshot {name!r}; allowed: {', '.join(SNAPSHOTS)}")
    return jobdir / RAW_DIR / snapshot_file(name)


def read_snapshot(path: Path) -> pd.DataFrame:
    """A snapshot CSV with :data:`SNAPSHOT_COLUMNS`."""
    df = pd.read_csv(path)
    missing = [c for c in SNAPSHOT_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    return df


def particle_table(jobdir: Path) -> pd.DataFrame:
    """The job's particles.txt (:data:`PARTICLE_COLUMNS`): each id's density and material."""
    return pd.read_csv(Path(jobdir) / PARTICLE_FILE, sep=r"\s+", comment="#", header=None,
                       names=list(PARTICLE_COLUMNS))


def limit_of(snapshot: pd.DataFrame, jobdir: Path, setup: dict[str, Any]) -> dict[str, Any]:
    """The ``timestep_limit*`` keys of a snapshot at the compaction gap, die in place
    (:mod:`comparison.measure.results.limit`; None where no contact limits the step)."""
    spec = setup["spec"]
    state = snapshot.merge(particle_table(jobdir)[["id", "density", "material"]], on="id",
                           how="left")
    if state["material"].isna().any():
        raise ValueError(f"snapshot ids not in {PARTICLE_FILE}")
    net = timestep_limit.network_of(state, setup, float(spec["process"]["compaction_gap"]))
    limit = timestep_limit.timestep_limit(net)
    keys = dict.fromkeys(timestep_limit.RESULT_KEYS)
    if limit is not None:
        keys.update(limit.as_dict(), timestep_limit_ratio=float(spec["timestep"])
                    / limit.timestep_limit)
    return keys


def measure(jobdir: Path, setup: dict[str, Any], run_info: dict[str, Any]) -> dict[str, Any]:
    """Compute results.json from a job's raw output; writes both outputs atomically.

    ``setup`` is the job's setup.json; ``run_info`` holds what only the backend
    knows: ``simulator_version``, ``wall_time``, ``n_steps`` and any extras.
    """
    setup = settled_setup(jobdir, setup)
    spec, derived = setup["spec"], setup["derived"]
    ts = pd.read_csv(jobdir / RAW_DIR / RAW_TIMESERIES)
    missing = [c for c in TIMESERIES_COLUMNS if c not in ts.columns
               and c not in TIMESERIES_OPTIONAL]
    if missing:
        raise ValueError(f"raw timeseries lacks columns {missing}")
    present = [c for c in TIMESERIES_COLUMNS if c in ts.columns]
    if not np.isfinite(ts[present].to_numpy(float)).all():
        raise ValueError("raw timeseries holds NaN or infinite values")
    ts["punch_gap"] = ts["punch_z"]  # lower punch face at z = 0
    stages = derived["schedule"]
    ts["stage"] = [_stage_at(t, stages) for t in ts["time"]]
    area = derived["cross_section_area"]
    geom = spec["geometry"]
    die = (0.5 * geom["die_diameter"], int(derived["n_segments"]))
    snaps = {n: read_snapshot(snapshot_path(jobdir, n)) for n in SNAPSHOTS}
    gap_final = spec["process"]["compaction_gap"]
    c1 = count_contacts(snaps["removal_t1"])
    c2 = count_contacts(snaps["removal_t2"])
    compaction = ts[ts["stage"].isin(["compaction", "retraction"])]
    n0 = derived["n_particles"]
    final = snaps["final"]
    lost = particles_lost(final, n0)
    start = snaps["compaction_start"]
    top = bed_top(start)
    v_spheres = sphere_volume(start)
    factory = derived.get("factory_solid_fraction")
    porosities = {
        "porosity_initial": porosity(start, area, 0.0, top, die),
        "porosity_final": porosity(snaps["max_compaction"], area, 0.0, gap_final, die),
        **compact_envelope(final),
        "porosity_nominal_initial": nominal_porosity(v_spheres, area * top),
        "porosity_nominal_final": nominal_porosity(v_spheres, area * gap_final),
        "porosity_nominal_retraction": nominal_porosity(
            v_spheres, area * spec["process"]["retraction_gap"]),
        "porosity_factory": None if factory is None else 1.0 - float(factory),
    }
    test, curve = strength_of(jobdir, setup, ts, final)
    if curve is not None:
        ts.loc[curve.index, "platen_displacement"] = curve["platen_displacement"]
    wall_time = float(run_info["wall_time"])
    n_steps = int(run_info["n_steps"])
    results = {
        "status": "ok",
        "failure_reason": None,
        "job_id": setup["job_id"],
        "simulator": spec["simulator"],
        "simulator_version": run_info["simulator_version"],
        "law": spec["law"],
        "friction_cap": spec["friction_cap"],
        "max_punch_force": float(compaction["punch_force"].max()),
        "max_punch_force_time": float(compaction.loc[compaction["punch_force"].idxmax(),
                                                     "time"]),
        "eliminated_contacts_percent": eliminated_percent(c1, c2),
        "contacts_t1": c1,
        "contacts_t2": c2,
        **porosities,
        "particles_lost": lost,
        "kinetic_energy_final": float(ts["kinetic_energy"].iloc[-1]),
        **stability.of_timeseries(ts, setup).as_dict(),
        **stability.of_strength(ts, setup),
        **limit_of(snaps["max_compaction"], jobdir, setup),
        **settling_results(read_settling(jobdir)),
        **test,
        "wall_time": wall_time,
        "n_steps": n_steps,
        "steps_per_second": n_steps / wall_time if wall_time > 0 else None,
        **{k: v for k, v in run_info.items() if k not in ("wall_time", "n_steps")},
    }
    out = ts[["time", "stage", "punch_z", "punch_gap", "punch_force", "lower_punch_force",
              *(c for c in TIMESERIES_COLUMNS if c.startswith("kinetic_energy") and c in ts),
              "n_particles", *(c for c in ("n_contacts", "bed_top") if c in ts),
              *(c for c in STRENGTH_OUTPUT_COLUMNS if c in ts)]]
    write_text_atomic(jobdir / TIMESERIES_FILE, out.to_csv(index=False, float_format="%.10g"))
    from comparison.integrity import write_results

    write_results(jobdir, results)
    return results


#: timeseries.csv's columns of the diametral test (a job with ``process.strength`` only).
STRENGTH_OUTPUT_COLUMNS = ("platen_gap", "platen_displacement", "platen_force",
                           "platen_force_a", "platen_force_b", "lower_punch_shear")


def strength_of(jobdir: Path, setup: dict[str, Any], ts: pd.DataFrame,
                final: pd.DataFrame) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """The diametral test's keys (:mod:`comparison.measure.results.strength`; all None
    without a test) and its rows with ``platen_displacement`` (None without a test)."""
    keys: dict[str, Any] = dict.fromkeys(test_metrics.RESULT_KEYS)
    raw = jobdir / RAW_DIR
    if "strength" not in setup["derived"] or not (raw / STRENGTH_FILE).is_file():
        return keys, None
    import json

    record = json.loads((raw / STRENGTH_FILE).read_text())
    start = next(s["start"] for s in setup["derived"]["schedule"] if s["name"] == "strength")
    rows = ts[ts["time"] >= start - 1e-9]
    if rows.empty or "platen_force" not in rows:
        raise ValueError("raw timeseries holds no row of the diametral test")
    states = pd.read_csv(raw / STRENGTH_STATES)
    density = particle_table(jobdir).set_index("id")["density"]
    r = final["radius"].to_numpy(float)
    mass = float((density.loc[final["id"]].to_numpy(float) * 4.0 / 3.0 * np.pi * r**3).sum())
    spec = setup["spec"]
    values, curve = test_metrics.strength_results(
        rows, final, states, record, dt=float(spec["timestep"]), mass=mass,
        gravity=spec["process"]["gravity"], friction=float(spec["interactions"]["friction"]))
    keys.update(values)
    return keys, curve


def _stage_at(t: float, stages: list[dict[str, Any]]) -> str:
    for s in stages:
        if t <= s["end"] + 1e-12:
            return s["name"]
    return stages[-1]["name"]
