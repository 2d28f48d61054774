"""Run a contact scenario in one simulator and write ``contact.csv`` + ``meta.json``.

A backend module (:data:`BACKENDS`: ``comparison.yade_backend.contact``,
``comparison.liggghts.contact``) provides
``simulate(scenario, workdir) -> ContactRun``: it runs the simulator in
``workdir`` and returns the history as a DataFrame with :data:`COLUMNS` and the
metadata; and ``simulate_many([(scenario, workdir), ...])``, each one's run or its
:class:`SimulationFailed`. This module validates the frame and writes both files
atomically.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from comparison.config.errors import InputError, SimulationFailed
from comparison.contact.scenario import Scenario, load_scenario
from comparison.io import write_json_atomic, write_text_atomic

#: The contact-scenario backend module of each simulator.
BACKENDS = {"liggghts": "comparison.liggghts.contact", "yade": "comparison.yade_backend.contact"}
BASE_COLUMNS = ["time", "overlap", "normal_force", "tangential_force"]
BODY_COLUMNS = ["x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz"]
#: Column order of contact.csv: the contact, then sphere 1, then sphere 2
#: (the sphere-2 columns only when the second body is a sphere).
COLUMNS = BASE_COLUMNS + [f"{c}1" for c in BODY_COLUMNS] + [f"{c}2" for c in BODY_COLUMNS]


@dataclass(frozen=True)
class ContactRun:
    """What a backend returns: the history and ``meta.json`` content."""

    frame: pd.DataFrame
    meta: dict[str, Any]


def expected_columns(scenario: Scenario) -> list[str]:
    """contact.csv columns for this scenario (no sphere-2 block against a wall)."""
    from comparison.contact.scenario import SphereBody

    two_spheres = isinstance(scenario.bodies[1], SphereBody)
    return COLUMNS if two_spheres else COLUMNS[: len(BASE_COLUMNS) + len(BODY_COLUMNS)]


def run_contact(scenario_path: Path, simulator: str, out_dir: Path) -> Path:
    """Load, run in ``simulator`` ('yade' or 'liggghts'), write outputs; returns the CSV."""
    (got,) = run_contacts([(scenario_path, out_dir)], simulator)
    if isinstance(got, Exception):
        raise got
    return got


def run_contacts(
    items: Sequence[tuple[Path, Path]], simulator: str
) -> list[Path | SimulationFailed]:
    """Run each ``(scenario file, output directory)`` as :func:`run_contact` does, the
    simulator's way for several (YADE: one process for all, LIGGGHTS: one each).

    Every scenario is loaded first: a bad one raises :class:`InputError` before anything
    runs. Returns each one's CSV, or the :class:`SimulationFailed` of the one that
    failed (the others are run and written all the same).
    """
    if simulator not in BACKENDS:
        raise InputError(f"unknown simulator {simulator!r}; allowed: {', '.join(BACKENDS)}")
    scenarios = [load_scenario(path) for path, _ in items]
    # the simulators run inside work-*/ and are handed absolute paths only
    outs = [Path(out).resolve() for _, out in items]
    for out in outs:
        (out / f"work-{simulator}").mkdir(parents=True, exist_ok=True)
    backend = importlib.import_module(BACKENDS[simulator])
    runs = backend.simulate_many(
        [(sc, out / f"work-{simulator}") for sc, out in zip(scenarios, outs, strict=True)]
    )
    done: list[Path | SimulationFailed] = []
    for scenario, out, run in zip(scenarios, outs, runs, strict=True):
        try:
            done.append(run if isinstance(run, Exception) else _write(scenario, simulator,
                                                                       out, run))
        except SimulationFailed as err:
            done.append(err)
    return done


def _write(scenario: Scenario, simulator: str, out_dir: Path, run: ContactRun) -> Path:
    """Check ``run``'s columns and write ``contact.csv`` and ``meta.json``."""
    cols = expected_columns(scenario)
    missing = [c for c in cols if c not in run.frame.columns]
    if missing:
        raise SimulationFailed(f"{simulator} backend did not produce columns {missing}",
                               log=run.meta.get("log"))
    csv_path = out_dir / "contact.csv"
    write_text_atomic(csv_path, run.frame[cols].to_csv(index=False, float_format="%.10e"))
    write_json_atomic(out_dir / "meta.json", run.meta)
    return csv_path
