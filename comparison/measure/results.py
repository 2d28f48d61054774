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
    ``kinetic_energy_rotational``), ``n_particles`` (particles still in the domain),
    ``n_contacts`` (particle–particle contacts) and ``bed_top`` (highest sphere top) [m].
``raw/snapshot_<name>.csv``
    particle state at the named instants (:data:`SNAPSHOTS`), columns
    ``id, radius, x, y, z, vx, vy, vz``.

:func:`measure` turns that into ``results.json`` and ``timeseries.csv``
(written atomically). Definitions, used for both simulators alike:

porosity
    every porosity is a fraction (the report prints percent). 1 − V_solid / V_cavity,
    V_cavity = die polygon area × height; V_solid is the volume of the *union* of
    the spheres inside that cavity (overlaps counted once): the sum of the sphere
    volumes minus every pairwise lens overlap, minus the caps beyond the punch
    faces and beyond the die's side planes (triple overlaps and the wedge beyond
    two side planes at a polygon vertex are neglected; on the demo bed at 8 mm the
    union agrees with a Monte Carlo estimate to 3e-4). ``porosity_initial``: the
    poured bed at the start of compaction, height = top of the bed (highest sphere
    top); ``porosity_final``: at maximum compaction, height = punch gap;
    ``porosity_compact``: the ejected compact at rest (snapshot ``final``), the
    largest cluster of touching spheres in its own envelope, the cylinder
    measured from the particles (``compact_height`` = highest sphere top − lowest
    sphere bottom, ``compact_radius`` = largest distance of a sphere's surface from
    the cluster's axis through its centroid, ``compact_particles``).
    ``porosity_nominal_*``: 1 − Σ sphere volumes / V, overlaps counted as solid
    twice, as a porosity computed from the particles' mass and density is:
    ``_initial`` (die area × bed top), ``_final`` (× punch gap), ``_retraction``
    (× retraction gap), ``_compact`` (the compact's envelope); ``porosity_factory``:
    1 − the factory's solid fraction (the initial packing in its generation region).
contacts
    particle–particle pairs with a positive overlap, counted from the snapshots
    at matrix removal + ``contact_times`` (0.01 s and 0.05 s);
    ``eliminated_contacts_percent`` = 100 (N₁ − N₂)/N₁ (paper §2.3,
    :func:`eliminated_percent`).
stability
    ``stable``, ``instability_gap`` [m] (None when stable), ``peak_kinetic_energy`` [J]
    and the other keys of :mod:`comparison.measure.stability`, from the timeseries alone
    (:func:`comparison.measure.stability.of_timeseries`: existing job directories can be
    re-evaluated).
particles lost
    particles below the lower punch face minus one diameter, or outside the
    domain (escaped: LIGGGHTS drops them, YADE parks them; neither writes them to
    a snapshot), at the end (:func:`particles_lost`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison.formats import (
    SETTLING_FILE,
    SNAPSHOT_COLUMNS,
    SNAPSHOTS,
    TIMESERIES_COLUMNS,
    TIMESERIES_OPTIONAL,
)
from comparison.inputs.schedule import shift_stages
from comparison.io import write_text_atomic
from comparison.layout import (  # noqa: F401  (results.RESULTS_FILE etc. are the same names)
    RAW_DIR,
    RAW_TIMESERIES,
    RESULTS_FILE,
    TIMESERIES_FILE,
)
from comparison.measure import stability

__all__ = ["SNAPSHOTS", "SNAPSHOT_COLUMNS", "TIMESERIES_COLUMNS", "measure"]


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


def die_wall_caps(pos: np.ndarray, r: np.ndarray, die_radius: float,
                  n_sides: int) -> np.ndarray:
    """Volume of each sphere beyond the side planes of the die (regular ``n_sides``-gon
    inscribed in ``die_radius``, a vertex at angle 0, as :mod:`comparison.inputs.geometry`).

    Each sphere loses its cap beyond the side plane it crosses most: a sphere at a
    vertex also crosses the neighbouring plane, and summing both caps would count
    nearly the whole cap twice at many sides. What lies beyond the second plane
    only is neglected (none at a side's middle, a sliver near a vertex).
    """
    pos = np.asarray(pos, float).reshape(-1, 3)
    r = np.asarray(r, float)
    if not len(r):
        return np.zeros(0)
    angles = math.pi * (2.0 * np.arange(n_sides) + 1.0) / n_sides  # side normals
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    apothem = die_radius * math.cos(math.pi / n_sides)
    out = pos[:, :2] @ normals.T - apothem  # signed distance of the centre beyond each side
    return cap_volume(r, r + out.max(axis=1))


def solid_volume(snapshot: pd.DataFrame, z_bottom: float, z_top: float,
                 die: tuple[float, int] | None = None) -> float:
    """Union volume of the spheres between two planes (pairwise lens correction).

    ``die``: (radius, sides) of the die polygon; the parts of the spheres beyond
    its side planes are not counted either.
    """
    pos = snapshot[["x", "y", "z"]].to_numpy(float)
    r = snapshot["radius"].to_numpy(float)
    inside = (pos[:, 2] + r > z_bottom) & (pos[:, 2] - r < z_top)
    pos, r = pos[inside], r[inside]
    v = 4.0 / 3.0 * math.pi * r**3
    v -= cap_volume(r, z_bottom - (pos[:, 2] - r))
    v -= cap_volume(r, (pos[:, 2] + r) - z_top)
    if die is not None:
        v -= die_wall_caps(pos, r, *die)
    pairs, _ = contact_pairs(pos, r)
    total = float(v.sum())
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.linalg.norm(pos[i] - pos[j], axis=1)
        total -= float(lens_volume(d, r[i], r[j]).sum())
    return total


def porosity(snapshot: pd.DataFrame, area: float, z_bottom: float, z_top: float,
             die: tuple[float, int] | None = None) -> float:
    """1 − V_solid/V_cavity for the cavity of cross-section ``area`` between two planes."""
    return 1.0 - solid_volume(snapshot, z_bottom, z_top, die) / (area * (z_top - z_bottom))


def sphere_volume(snapshot: pd.DataFrame) -> float:
    """Sum of the sphere volumes (overlaps counted twice) [m³]."""
    return float((4.0 / 3.0 * math.pi * snapshot["radius"].to_numpy(float) ** 3).sum())


def nominal_porosity(solid: float, volume: float) -> float:
    """1 − ``solid``/``volume``: a porosity from the particles' summed volume."""
    return 1.0 - solid / volume


def largest_cluster(snapshot: pd.DataFrame) -> pd.DataFrame:
    """The rows of the largest set of spheres connected by contacts (positive overlap)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(snapshot)
    if n < 2:
        return snapshot
    pos = snapshot[["x", "y", "z"]].to_numpy(float)
    pairs, _ = contact_pairs(pos, snapshot["radius"].to_numpy(float))
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    return snapshot[label == np.bincount(label).argmax()]


def compact_envelope(snapshot: pd.DataFrame) -> dict[str, Any]:
    """The ejected compact: its envelope measured from the particles and its porosities.

    The compact is :func:`largest_cluster`; its envelope the cylinder about the
    vertical axis through the cluster's centroid, from the lowest sphere bottom to
    the highest sphere top, of radius the largest distance of a sphere surface from
    that axis. ``porosity_compact`` counts the union volume (overlaps once),
    ``porosity_nominal_compact`` the summed sphere volumes.
    """
    c = largest_cluster(snapshot)
    if c.empty:  # every particle lost
        return dict.fromkeys(("compact_particles", "compact_height", "compact_radius",
                              "porosity_compact", "porosity_nominal_compact"))
    r = c["radius"].to_numpy(float)
    x, y, z = (c[k].to_numpy(float) for k in ("x", "y", "z"))
    rho = np.hypot(x - x.mean(), y - y.mean()) + r
    z_bottom, z_top = float((z - r).min()), float((z + r).max())
    radius = float(rho.max())
    volume = math.pi * radius**2 * (z_top - z_bottom)
    return {
        "compact_particles": len(c),
        "compact_height": z_top - z_bottom,
        "compact_radius": radius,
        "porosity_compact": 1.0 - solid_volume(c, z_bottom, z_top) / volume,
        "porosity_nominal_compact": nominal_porosity(sphere_volume(c), volume),
    }


def eliminated_percent(c1: int, c2: int) -> float | None:
    """Contacts lost between the two counting instants, percent of the first (paper §2.3)."""
    return 100.0 * (c1 - c2) / c1 if c1 else None


def particles_lost(final: pd.DataFrame, n0: int) -> int:
    """Particles of the ``n0`` not in the final snapshot, or in it below the lower punch face
    (z = 0) minus one diameter, or with a non-finite height."""
    z = final["z"].to_numpy(float)
    kept = np.isfinite(z) & (z > -2.0 * final["radius"].to_numpy(float))
    return n0 - int(kept.sum())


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
        **settling_results(read_settling(jobdir)),
        "wall_time": wall_time,
        "n_steps": n_steps,
        "steps_per_second": n_steps / wall_time if wall_time > 0 else None,
        **{k: v for k, v in run_info.items() if k not in ("wall_time", "n_steps")},
    }
    out = ts[["time", "stage", "punch_z", "punch_gap", "punch_force", "lower_punch_force",
              *(c for c in TIMESERIES_COLUMNS if c.startswith("kinetic_energy") and c in ts),
              "n_particles", *(c for c in ("n_contacts", "bed_top") if c in ts)]]
    write_text_atomic(jobdir / TIMESERIES_FILE, out.to_csv(index=False, float_format="%.10g"))
    from comparison.campaigns.integrity import write_results

    write_results(jobdir, results)
    return results


def _stage_at(t: float, stages: list[dict[str, Any]]) -> str:
    for s in stages:
        if t <= s["end"] + 1e-12:
            return s["name"]
    return stages[-1]["name"]
