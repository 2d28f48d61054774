"""One tidy table of every job: what defined it, what it measured, where it ran.

``job_table(DIR)`` reads every ``DIR/<job_id>/setup.json`` and, where present,
``results.json``; a job without results is listed with status ``missing``, a
failed one with its reason — nothing is dropped. A finished job whose results.json
predates the stability keys gets them evaluated from its timeseries. The table is written to
``DIR/results.csv``; in pandas: ``pd.read_csv("DIR/results.csv")``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from comparison.io import write_text_atomic
from comparison.layout import SETUP_FILE
from comparison.measure import results

TABLE_FILE = "results.csv"
#: Columns taken from setup.json (definition and derived numbers).
DEFINITION = ["job_id", "setup", "psd", "law", "friction_cap", "simulator", "seed",
              "timestep", "rayleigh_percent", "tolerance", "n_facets", "punch_speed",
              "n_particles", "simulated_time", "process_time", "n_steps_planned",
              "solid_volume", "cross_section_area"]
#: Columns taken from results.json.
MEASURED = ["status", "failure_reason", "max_punch_force", "max_punch_force_time",
            "eliminated_contacts_percent", "contacts_t1", "contacts_t2", "porosity_initial",
            "porosity_final", "porosity_compact", "compact_height", "compact_radius",
            "compact_particles", "porosity_nominal_initial", "porosity_nominal_final",
            "porosity_nominal_retraction", "porosity_nominal_compact", "porosity_factory",
            "particles_lost", "kinetic_energy_final", "stable",
            "instability_gap", "peak_kinetic_energy", "peak_kinetic_energy_rotational",
            "timestep_limit", "timestep_limit_ratio", "wall_time", "n_steps",
            "steps_per_second", "simulator_version", "package_version", "git_commit",
            "remeasured_by", "host",
            "threads", "creation", "started", "finished", "settled_by", "settle_wall_time",
            "settling_until", "settling_time_taken", "settling_at_rest",
            "settling_kinetic_energy",
            # the diametral test (process.strength; empty without it)
            "strength_peak_force", "strength_peak_displacement", "tensile_strength",
            "strength_peak_force_raw", "strength_plateau_force", "strength_diameter",
            "strength_thickness", "strength_end_reason",
            "strength_contacts_start", "strength_contacts_broken_peak",
            "strength_contacts_broken_end", "strength_fragments", "strength_largest_fragment",
            "strength_lower_punch_shear_at_peak", "strength_stable"]


def job_row(jobdir: Path) -> dict[str, Any] | None:
    """One row for a job directory, or None when it is not a job directory."""
    try:
        setup = json.loads((jobdir / SETUP_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if "spec" not in setup or "derived" not in setup:
        return None
    d = setup["derived"]
    row: dict[str, Any] = {k: d.get(k) for k in DEFINITION}
    row["job_id"] = setup["job_id"]
    row["n_steps_planned"] = d.get("n_steps")
    row.update(dict.fromkeys(MEASURED))
    row["status"] = "missing"
    try:
        res = json.loads((jobdir / results.RESULTS_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        res = None
    if res:
        if res.get("status") == "ok" and "stable" not in res:
            res = {**res, **results.stability_of(jobdir, setup)}  # a job finished before the keys
        row.update({k: res.get(k) for k in MEASURED})
    return row


def job_table(out: Path, *, write: bool = True) -> pd.DataFrame:
    """The table of every job under ``out`` (sorted), written to ``out/results.csv``."""
    rows = [r for d in sorted(Path(out).iterdir()) if d.is_dir() and not d.name.startswith("_")
            for r in [job_row(d)] if r is not None]
    df = pd.DataFrame(rows, columns=DEFINITION + MEASURED)
    if not df.empty:
        df = df.sort_values(["setup", "psd", "law", "simulator", "seed"], kind="stable")
        df = df.reset_index(drop=True)
    if write:
        write_text_atomic(Path(out) / TABLE_FILE, df.to_csv(index=False))
    return df
