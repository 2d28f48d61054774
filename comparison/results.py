"""Measurements of a die-compaction run, one schema for both simulators.

A backend runs its simulator and leaves *raw output* in the job directory in
this simulator-independent form (written by the YADE script / parsed from the
LIGGGHTS dumps by the backend):

``raw/timeseries.csv``
    one row per save interval: ``time`` [s], ``punch_z`` (upper punch face
    height) [m], ``punch_force`` (z force the particles exert on the upper
    punch, positive pushing it up) [N], ``lower_punch_force`` [N] (same sign
    convention, positive pushing it down), ``kinetic_energy`` [J] (translational
    + rotational, particles; the parts as ``kinetic_energy_translational`` and
    ``kinetic_energy_rotational``), ``n_particles`` (particles still in the domain).
``raw/snapshot_<name>.csv``
    particle state at the named instants (:data:`SNAPSHOTS`), columns
    ``id, radius, x, y, z, vx, vy, vz``.

:func:`measure` turns that into ``results.json`` and ``timeseries.csv``
(written atomically). Definitions, used for both simulators alike:

porosity
    1 − V_solid / V_cavity, V_cavity = die polygon area × height; V_solid is the
    volume of the *union* of the spheres inside that cavity: the sum of the
    sphere volumes minus every pairwise lens overlap, minus the caps beyond the
    punch faces (triple overlaps are neglected). ``porosity_initial``: at the
    start of compaction, height = top of the bed (highest sphere top);
    ``porosity_final``: at maximum compaction, height = punch gap.
contacts
    particle–particle pairs with a positive overlap, counted from the snapshots
    at matrix removal + ``contact_times`` (0.01 s and 0.05 s);
    ``eliminated_contacts_percent`` = 100 (N₁ − N₂)/N₁ (paper §2.3).
stability
    ``stable``, ``instability_gap`` [m] (None when stable), ``peak_kinetic_energy`` [J]
    and the other keys of :mod:`comparison.stability`, from the timeseries alone
    (:func:`comparison.stability.of_timeseries`: existing job directories can be
    re-evaluated).
particles lost
    particles below the lower punch face minus one diameter, or outside the
    domain, at the end.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison import stability
from comparison.formats import (
    SETTLING_FILE,
    SNAPSHOT_COLUMNS,
    SNAPSHOTS,
    TIMESERIES_COLUMNS,
    TIMESERIES_OPTIONAL,
)
from comparison.io import write_text_atomic
from comparison.schedule import shift_stages

__all__ = ["SNAPSHOTS", "SNAPSHOT_COLUMNS", "TIMESERIES_COLUMNS", "measure"]

RAW_DIR = "raw"
RAW_TIMESERIES = "timeseries.csv"
RESULTS_FILE = "results.json"
TIMESERIES_FILE = "timeseries.csv"

#: Keys every results.json has, whatever the status.
RESULT_KEYS = (
    "status", "failure_reason", "job_id", "simulator", "simulator_version", "law",
    "friction_cap", "max_punch_force", "eliminated_contacts_percent", "contacts_t1",
    "contacts_t2", "porosity_initial", "porosity_final", "particles_lost",
    "kinetic_energy_final", "wall_time", "n_steps", "steps_per_second",
    *stability.RESULT_KEYS,
    "settling_until", "settling_time_taken", "settling_steps", "settling_at_rest",
    "settling_kinetic_energy", "settling_kinetic_energy_threshold",
)
#: results.json key -> raw/settling.json key.
SETTLING_KEYS = {
    "settling_until": "until",
    "settling_time_taken": "time",
    "settling_steps": "step",
    "settling_at_rest": "at_rest",
    "settling_kinetic_energy": "kinetic_energy",
    "settling_kinetic_energy_threshold": "kinetic_energy_threshold",
}


def read_settling(jobdir: Path) -> dict[str, Any] | None:
    """raw/settling.json of a job (how its settling ended), None when absent."""
    path = Path(jobdir) / RAW_DIR / SETTLING_FILE
    try:
        return dict(json.loads(path.read_text()))
    except FileNotFoundError:
        return None


def settling_results(record: dict[str, Any] | None) -> dict[str, Any]:
    """The settling keys of results.json from a settling record (None without one)."""
    if record is None:
        return dict.fromkeys(SETTLING_KEYS)
    return {k: record.get(v) for k, v in SETTLING_KEYS.items()}


def settled_setup(jobdir: Path, setup: dict[str, Any]) -> dict[str, Any]:
    """``setup`` with its schedule moved to where the run's settling really ended.

    setup.json's schedule settles for ``settling.max_time`` (or the fixed
    ``settling_time``); raw/settling.json says when settling ended, and every later
    stage, matrix removal and the contact-counting times move with it. Without a
    record (raw output from before it existed) the setup is returned unchanged.
    """
    record = read_settling(jobdir)
    if record is None:
        return setup
    derived = setup["derived"]
    stages = shift_stages(derived["schedule"], float(record["time"]))
    rest = next(st for st in stages if st["name"] == "rest")
    return {**setup, "derived": {**derived, "schedule": stages,
                                 "matrix_removal_time": rest["start"]}}


def snapshot_path(jobdir: Path, name: str) -> Path:
    """Where a backend writes snapshot ``name``."""
    if name not in SNAPSHOTS:
        raise ValueError(f"unknown snapshot {name!r}; allowed: {', '.join(SNAPSHOTS)}")
    return jobdir / RAW_DIR / f"snapshot_{name}.csv"


def read_snapshot(path: Path) -> pd.DataFrame:
    """A snapshot CSV with :data:`SNAPSHOT_COLUMNS`."""
    df = pd.read_csv(path)
    missing = [c for c in SNAPSHOT_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    return df


def contact_pairs(pos: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i < j) of overlapping spheres and their overlaps."""
    from scipy.spatial import cKDTree

    if len(radius) < 2:
        return np.empty((0, 2), dtype=int), np.empty(0)
    tree = cKDTree(pos)
    pairs = tree.query_pairs(2.0 * float(np.max(radius)), output_type="ndarray")
    if pairs.size == 0:
        return np.empty((0, 2), dtype=int), np.empty(0)
    d = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    overlap = radius[pairs[:, 0]] + radius[pairs[:, 1]] - d
    keep = overlap > 0.0
    return pairs[keep], overlap[keep]


def count_contacts(snapshot: pd.DataFrame) -> int:
    """Particle–particle contacts (positive overlap) in a snapshot."""
    pos = snapshot[["x", "y", "z"]].to_numpy(float)
    pairs, _ = contact_pairs(pos, snapshot["radius"].to_numpy(float))
    return len(pairs)


def lens_volume(d: np.ndarray, r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Volume of the intersection of two spheres at centre distance ``d``."""
    d = np.asarray(d, float)
    r1 = np.asarray(r1, float)
    r2 = np.asarray(r2, float)
    v = (math.pi * (r1 + r2 - d) ** 2
         * (d * d + 2 * d * r2 - 3 * r2 * r2 + 2 * d * r1 + 6 * r1 * r2 - 3 * r1 * r1)
         / (12.0 * d))
    inside = d <= np.abs(r1 - r2)
    v = np.where(inside, 4.0 / 3.0 * math.pi * np.minimum(r1, r2) ** 3, v)
    return np.where(d >= r1 + r2, 0.0, v)


def cap_volume(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Volume of a spherical cap of height ``h`` (0 <= h <= 2r)."""
    h = np.clip(h, 0.0, 2.0 * r)
    return math.pi * h * h * (3.0 * r - h) / 3.0


def solid_volume(snapshot: pd.DataFrame, z_bottom: float, z_top: float) -> float:
    """Union volume of the spheres between two planes (pairwise lens correction)."""
    pos = snapshot[["x", "y", "z"]].to_numpy(float)
    r = snapshot["radius"].to_numpy(float)
    inside = (pos[:, 2] + r > z_bottom) & (pos[:, 2] - r < z_top)
    pos, r = pos[inside], r[inside]
    v = 4.0 / 3.0 * math.pi * r**3
    v -= cap_volume(r, z_bottom - (pos[:, 2] - r))
    v -= cap_volume(r, (pos[:, 2] + r) - z_top)
    pairs, _ = contact_pairs(pos, r)
    total = float(v.sum())
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.linalg.norm(pos[i] - pos[j], axis=1)
        total -= float(lens_volume(d, r[i], r[j]).sum())
    return total


def porosity(snapshot: pd.DataFrame, area: float, z_bottom: float, z_top: float) -> float:
    """1 − V_solid/V_cavity for the cavity of cross-section ``area`` between two planes."""
    return 1.0 - solid_volume(snapshot, z_bottom, z_top) / (area * (z_top - z_bottom))


def bed_top(snapshot: pd.DataFrame) -> float:
    """Height of the highest sphere top [m]."""
    return float((snapshot["z"] + snapshot["radius"]).max())


def failed_results(job_id: str, simulator: str, law: str, reason: str,
                   **extra: Any) -> dict[str, Any]:
    """A results.json for a failed job: every key present, measurements None."""
    out: dict[str, Any] = dict.fromkeys(RESULT_KEYS)
    out.update(status="failed", failure_reason=reason, job_id=job_id, simulator=simulator,
               law=law)
    out.update(extra)
    return out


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
    snaps = {n: read_snapshot(snapshot_path(jobdir, n)) for n in SNAPSHOTS}
    gap_final = spec["process"]["compaction_gap"]
    c1 = count_contacts(snaps["removal_t1"])
    c2 = count_contacts(snaps["removal_t2"])
    compaction = ts[ts["stage"].isin(["compaction", "retraction"])]
    n0 = derived["n_particles"]
    final = snaps["final"]
    lost = n0 - int(((final["z"] > -final["radius"] * 2.0) & np.isfinite(final["z"])).sum())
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
        "eliminated_contacts_percent": 100.0 * (c1 - c2) / c1 if c1 else None,
        "contacts_t1": c1,
        "contacts_t2": c2,
        "porosity_initial": porosity(snaps["compaction_start"], area, 0.0,
                                     bed_top(snaps["compaction_start"])),
        "porosity_final": porosity(snaps["max_compaction"], area, 0.0, gap_final),
        "particles_lost": lost,
        "kinetic_energy_final": float(ts["kinetic_energy"].iloc[-1]),
        **stability.of_timeseries(ts, setup).as_dict(),
        **settling_results(read_settling(jobdir)),
        "wall_time": wall_time,
        "n_steps": n_steps,
        "steps_per_second": n_steps / wall_time if wall_time > 0 else None,
        **{k: v for k, v in run_info.items() if k not in ("wall_time", "n_steps")},
    }
    out = ts[["time", "stage", "punch_z", "punch_gap", "punch_force", "lower_punch_force",
              *(c for c in TIMESERIES_COLUMNS if c.startswith("kinetic_energy") and c in ts),
              "n_particles"]]
    write_text_atomic(jobdir / TIMESERIES_FILE, out.to_csv(index=False, float_format="%.10g"))
    from comparison.integrity import write_results

    write_results(jobdir, results)
    return results


def _stage_at(t: float, stages: list[dict[str, Any]]) -> str:
    for s in stages:
        if t <= s["end"] + 1e-12:
            return s["name"]
    return stages[-1]["name"]
