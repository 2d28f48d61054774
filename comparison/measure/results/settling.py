"""How a run's settling ended: ``raw/settling.json``, its keys in results.json, and the
setup's schedule moved to it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from comparison.inputs.schedule import shift_stages
from comparison.layout import RAW_DIR, SETTLING_FILE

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

