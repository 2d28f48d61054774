"""Frozen-state force parity: one state, one step of forces in both codes, the differences.

``cohesion-study frozen`` (:mod:`~comparison.diagnostics.frozen.command`); the state it
evaluates (:mod:`~comparison.diagnostics.frozen.state`); each code's frozen run
(:mod:`~comparison.diagnostics.frozen.runs`); what is compared, against which tolerances
(:mod:`~comparison.diagnostics.frozen.parity`). The names below are the package's face, with
the columns of the state it reads (:data:`comparison.formats.SETTLED_COLUMNS`).
"""

from comparison.diagnostics.frozen.command import (
    FROZEN_JSON,
    HISTORY_STEPS,
    PARTICLES_CSV,
    STATE_FILE,
    Options,
    run,
)
from comparison.diagnostics.frozen.parity import (
    FORCE_COLUMNS,
    ContactScale,
    compare,
    mean_contact_force,
    radial_die_force,
)
from comparison.diagnostics.frozen.runs import liggghts_files
from comparison.diagnostics.frozen.state import (
    check_gap,
    frozen_state,
    read_state,
    snapshot_state,
    state_csv,
)
from comparison.formats import SETTLED_COLUMNS

__all__ = [
    "FORCE_COLUMNS",
    "FROZEN_JSON",
    "HISTORY_STEPS",
    "PARTICLES_CSV",
    "SETTLED_COLUMNS",
    "STATE_FILE",
    "ContactScale",
    "Options",
    "check_gap",
    "compare",
    "frozen_state",
    "liggghts_files",
    "mean_contact_force",
    "radial_die_force",
    "read_state",
    "run",
    "snapshot_state",
    "state_csv",
]
