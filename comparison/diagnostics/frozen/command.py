"""Frozen-state force parity: one state, one step of forces in both codes, the differences.

``cohesion-study frozen JOBDIR --gap G [--state FILE] [--velocities] [--histories]
--out DIR`` (:func:`run`) takes one particle state, the job's setup and the upper
punch at gap ``G``, and lets each simulator compute the contact forces of exactly that
state; nothing moves in either code (LIGGGHTS: the compaction deck without
``fix nve/sphere`` and gravity; YADE: the compaction scene without the
``NewtonIntegrator``, ``yade_scripts/frozen.py``). Both run ``steps`` steps of the
job's timestep: one by default, so every contact is new and its tangential history
is v_t·dt in both codes; with ``--histories`` :data:`HISTORY_STEPS` steps, so that
every contact carries the history of that many steps at its frozen relative
velocity (N·v_t·dt while it sticks, the Coulomb cap once it slides). The punches are
at rest in both codes. With spins the two histories part: YADE turns a contact's shear
history about its normal by dt·n·(ω1 + ω2)/2 every step (``ScGeom::rotate``), LIGGGHTS
3.8 only projects it onto the tangent plane (``tangential_model_history.h``), a
difference linear in the spin (measured in ``tests/test_frozen.py``).

The state is :mod:`~comparison.diagnostics.frozen.state`, each code's run
:mod:`~comparison.diagnostics.frozen.runs`, what is compared and its tolerances
:mod:`~comparison.diagnostics.frozen.parity`. The command writes ``DIR/frozen.json`` and
``DIR/frozen_particles.csv`` and exits 0 when every check passes, 1 when one does not or
a simulator fails, 2 on bad input.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparison import simulators
from comparison.backends import load_setup
from comparison.config.errors import InputError, SimulationFailed
from comparison.diagnostics.frozen.parity import compare, mean_contact_force
from comparison.diagnostics.frozen.runs import run_liggghts_frozen, run_yade_frozen
from comparison.diagnostics.frozen.state import frozen_state, state_at_gap, state_csv
from comparison.io import finite, write_json_atomic, write_text_atomic
from comparison.targets import FROZEN

FROZEN_JSON = "frozen.json"
PARTICLES_CSV = "frozen_particles.csv"
STATE_FILE = "state.csv"
#: Frozen steps with ``--histories``: each contact carries this many steps of history.
HISTORY_STEPS = 50


@dataclass(frozen=True)
class Options:
    """What one frozen comparison does (see the module doc)."""

    gap: float
    velocities: bool = False
    histories: bool = False
    state: Path | None = None
    timeout: float = 1800.0

    @property
    def steps(self) -> int:
        return HISTORY_STEPS if self.histories else 1



def run(jobdir: Path, out: Path, options: Options) -> dict[str, Any]:
    """Compare the forces of one frozen state in both codes; write frozen.json + CSV."""
    # absolute: each code runs in its own directory below ``out``
    jobdir, out = Path(jobdir).resolve(), Path(out).resolve()
    setup = load_setup(jobdir)
    spec = setup["spec"]
    state, source = state_at_gap(jobdir, setup, options.gap, options.state)
    state = frozen_state(state, options.velocities)
    out.mkdir(parents=True, exist_ok=True)
    state_file = out / STATE_FILE
    write_text_atomic(state_file, state_csv(state))
    runs = {"gap": options.gap, "steps": options.steps, "timeout": options.timeout}
    forces, yade_info = run_yade_frozen(jobdir, state_file, out / "yade", **runs)
    walls: dict[str, dict[str, float]] = {
        "yade": {k: yade_info["with_die"][k] for k in ("punch_force", "lower_punch_force")}
    }
    for die, key in ((True, "liggghts"), (False, "liggghts_nodie")):
        f, w = run_liggghts_frozen(jobdir, setup, state_file, out / key, **runs, die=die)
        forces[key] = f
        if die:
            walls["liggghts"] = w
    missing = {k: sorted(set(state["id"]) - set(f.index)) for k, f in forces.items()}
    if any(missing.values()):
        raise SimulationFailed(f"particles missing from the output: {missing}")
    contacts = mean_contact_force(state, setup)
    scale = contacts.mean_force
    if not scale > 0.0:
        raise InputError(
            "the state has no sphere–sphere contact: nothing to compare",
            file=source,
            fix="take a compacted state (e.g. the max_compaction snapshot)",
        )
    tolerance = FROZEN["particles_moving" if options.velocities else "particles_at_rest"]
    summary, frame = compare(state, forces, walls, scale, tolerance)
    report = {
        "job": str(jobdir),
        "job_id": setup.get("job_id"),
        "law": spec["law"],
        "friction_cap": spec["friction_cap"],
        "state": source,
        "gap": options.gap,
        "velocities": options.velocities,
        "histories": options.histories,
        "steps": options.steps,
        "timestep": float(spec["timestep"]),
        "n_particles": len(state),
        "n_sphere_contacts": contacts.n_contacts,
        "max_overlap_fraction": contacts.max_overlap_fraction,
        "punch_z": {"yade": yade_info["with_die"]["punch_z"],
                    "liggghts": walls["liggghts"]["punch_z"]},
        "yade_interactions": yade_info["with_die"]["interaction_counts"],
        "yade_contact_model": yade_info["with_die"]["contact_model"],
        "versions": {"yade": simulators.version("yade"),
                     "liggghts": simulators.version("liggghts")},
        **summary,
    }
    report = finite(report)
    write_text_atomic(out / PARTICLES_CSV, state_csv(frame))
    write_json_atomic(out / FROZEN_JSON, report)
    return report

