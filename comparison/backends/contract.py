"""The backend contract: what a simulator's backend module is, and how a job is handed to it.

A backend is a module (:data:`BACKENDS`: ``comparison.liggghts.compaction``,
``comparison.yade_backend.compaction``) satisfying :class:`Backend`, one function::

    run(jobdir: Path, setup: dict, options: RunOptions) -> dict

It executes the job's step plan (``setup.json``'s ``derived.step_plan``,
:mod:`comparison.inputs.stepplan`) and runs its simulator inside ``jobdir`` from the prepared inputs
(``particles.txt`` or ``options.initial_state``, the STL files, ``setup.json``
already loaded as ``setup``), leaves the raw output described in
:mod:`comparison.measure.results` under ``jobdir/raw/`` and a log under
``jobdir/<simulator>.log``, and returns the *run info*: at least
``simulator_version``, ``wall_time`` [s] and ``n_steps``. It raises
:class:`comparison.config.errors.SimulationFailed` with a reason when the simulator
crashes, times out or produces nothing usable. Backends hold no state.
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from comparison.claims import STALE_AFTER
from comparison.config.errors import InputError
from comparison.formats import Mode
from comparison.layout import SETUP_FILE
from comparison.simulators import JOB_TIMEOUT


@dataclass(frozen=True)
class RunOptions:
    """How to run a job (not part of its identity).

    ``mode``: ``full`` settles from ``particles.txt`` then runs the process;
    ``settle`` runs only the settling stage and writes ``raw/settled.csv``;
    ``from_settled`` starts from ``initial_state`` where its settling ended (the
    ``settling.json`` beside it; the planned end of settling without one) and runs
    compaction, retraction, matrix removal and rest.
    """

    timeout: float = JOB_TIMEOUT
    threads: int = 1
    vtk: bool = False
    mode: Mode = "full"
    initial_state: Path | None = None
    #: Seconds without a heartbeat after which a claim on a shared bed is taken over.
    stale_after: float = STALE_AFTER


@runtime_checkable
class Backend(Protocol):
    """The backend contract (module doc): what :func:`run_job` calls on a simulator."""

    def run(self, jobdir: Path, setup: dict[str, Any], options: RunOptions) -> dict[str, Any]:
        """Run the prepared job in ``jobdir``; leave raw/ output; return the run info."""
        ...


#: The backend module of each simulator.
BACKENDS = {
    "liggghts": "comparison.liggghts.compaction",
    "yade": "comparison.yade_backend.compaction",
}


def backend(simulator: str) -> Backend:
    """The backend module of ``simulator``."""
    if simulator not in BACKENDS:
        raise InputError(f"unknown simulator {simulator!r}; allowed: {', '.join(BACKENDS)}")
    module = importlib.import_module(BACKENDS[simulator])
    if not isinstance(module, Backend):
        raise TypeError(f"{module.__name__} does not satisfy the Backend contract")
    return module


def load_setup(jobdir: Path) -> dict[str, Any]:
    """A prepared job's setup.json; InputError when the directory is not a job."""
    path = Path(jobdir) / SETUP_FILE
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("not a prepared job directory (no setup.json)", file=str(jobdir),
                         fix="run `cohesion-study prepare STUDY --out DIR` first") from None
    except json.JSONDecodeError as err:
        raise InputError(f"setup.json is not valid JSON: {err}", file=str(path)) from None
