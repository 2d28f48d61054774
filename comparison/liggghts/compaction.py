"""The LIGGGHTS die-compaction backend: :func:`run`, the contract of
:class:`comparison.backends.Backend`.

One pass per run: the plan (:func:`comparison.liggghts.plan.plan`, from the job's
``derived.step_plan``) and the contact model (:func:`comparison.liggghts.render.mapping`)
once; the deck rendered from both (:func:`comparison.liggghts.render.render`) and run
with :func:`comparison.simulators.run_liggghts` inside the job directory (the deck reads
``matrix.stl``, ``lower_punch.stl``, ``upper_punch.stl`` there); the output parsed
(:mod:`comparison.liggghts.io`) and, settling until rest, the settled step checked and
the plan taken from there on. The deck and its timing: :mod:`comparison.liggghts`.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison.backends import SETTLED_FILE, RunOptions
from comparison.config.errors import InputError, ReadError, SimulationFailed
from comparison.inputs import schedule
from comparison.inputs.schedule import settled_row_time, settling_end, settling_record
from comparison.inputs.strength import platen_force as strength_force
from comparison.inputs.strength import strength_end, strength_record
from comparison.io import write_json_atomic, write_text_atomic
from comparison.layout import SETTLING_FILE, STRENGTH_FILE, STRENGTH_STATE_COLUMNS, STRENGTH_STATES
from comparison.liggghts import deck as lr
from comparison.liggghts import strength as strength_deck
from comparison.liggghts.io import (
    LOG,
    SETTLED_DUMP,
    THERMO_COLUMNS,
    THERMO_FILE,
    check_run,
    csv_text,
    initial_atoms,
    parse_dump,
    parse_thermo,
    settled_frame,
    settled_step_of_log,
    snapshot_dump,
    snapshot_frame,
    timeseries_frame,
)
from comparison.liggghts.plan import Plan, plan
from comparison.liggghts.render import DECK, VTK_DIR, mapping, render
from comparison.measure import results
from comparison.simulators import run_liggghts, version

# ------------------------------------------------------------------ settling


def start_record(setup: dict[str, Any], options: RunOptions) -> dict[str, Any] | None:
    """A from_settled run's settling record (:func:`comparison.inputs.schedule.start_record`)."""
    if options.mode != "from_settled":
        return None
    if options.initial_state is None:
        raise InputError("mode from_settled needs options.initial_state (a settled.csv)")
    try:
        return schedule.start_record(setup, options.initial_state)
    except ValueError as err:
        raise ReadError(str(err)) from None


def _check_energies(blocks: list[pd.DataFrame], steps: list[int]) -> dict[int, float]:
    """Kinetic energy (translational + rotational) of the bed at ``steps``, from thermo."""
    thermo = pd.concat(blocks, ignore_index=True).drop_duplicates("step", keep="first")
    thermo = thermo.set_index("step")
    have = [s for s in steps if s in thermo.index]
    ke = (thermo.loc[have, "ke_translational"] + thermo.loc[have, "ke_rotational"])
    return {int(s): float(v) for s, v in ke.items()}


def _settled(
    blocks: list[pd.DataFrame], pl: Plan, setup: dict[str, Any], log: Path
) -> tuple[Plan, dict[str, Any]]:
    """Where the deck's settling loop ended: its marker, checked against the criterion
    evaluated here on the thermo rows of the check steps; the plan from there on."""
    step = settled_step_of_log(log)
    sp = pl.settling
    checks = [s for s in sp.check_steps() if s <= step]
    ke = _check_energies(blocks, checks)
    try:
        expected, at_rest = settling_end(sp, ke)
    except KeyError as err:
        raise ReadError(f"thermo output lacks the check step {err}") from None
    if expected != step:
        raise ReadError(
            f"LIGGGHTS ended settling at step {step}, the criterion holds first at step "
            f"{expected}"
        )
    new = plan(setup, pl.mode, step)
    time = settled_row_time(step, new.every, new.save_interval, sp.max_step,
                            float(setup["derived"]["schedule"][0]["end"]))
    return new, settling_record(sp, step, at_rest, ke[step], time=time,
                                simulator="liggghts", dt=pl.dt)


def _fixed_settling_record(
    blocks: list[pd.DataFrame], pl: Plan, setup: dict[str, Any]
) -> dict[str, Any]:
    """The settling record of a run that settled for the fixed time."""
    step = pl.stages["settling"][1]
    ke = _check_energies(blocks, [step]).get(step)
    return settling_record(pl.settling, step, None, ke,
                           time=float(setup["derived"]["schedule"][0]["end"]),
                           simulator="liggghts", dt=pl.dt)


# ------------------------------------------------------------------ running


def _runs_strength(pl: Plan) -> bool:
    """Whether the run reaches the diametral test (its stage starts within the span)."""
    return pl.strength is not None and pl.first_step <= pl.stages["strength"][0] < pl.last_step


def _outputs(pl: Plan) -> list[str]:
    names = [THERMO_FILE, *(snapshot_dump(n) for n in pl.snapshots)]
    if _runs_strength(pl):
        names.append(strength_deck.STRENGTH_DUMP)
    return [*names, SETTLED_DUMP] if pl.mode == "settle" else names


def _strength_ended(blocks: list[pd.DataFrame], pl: Plan, setup: dict[str, Any], log: Path,
                    settled_step: int | None) -> tuple[Plan, dict[str, Any]]:
    """Where the deck's strength loop ended: its marker, checked against the stop rule
    (:func:`comparison.inputs.strength.strength_end`) on the thermo rows of the checks;
    the plan to that step and ``raw/strength.json``."""
    assert pl.strength is not None
    step = strength_deck.end_step_of_log(log)
    start = pl.stages["strength"][0]
    thermo = pd.concat(blocks, ignore_index=True).drop_duplicates("step", keep="first")
    thermo = thermo.set_index("step")
    checks = [c for c in pl.strength.check_steps(start, pl.every) if c <= step]
    have = [c for c in checks if c in thermo.index]
    force = {int(c): float(strength_force(thermo.loc[c, "platen_a_fx"],
                                          thermo.loc[c, "platen_b_fx"])) for c in have}
    try:
        expected, reason, peak = strength_end(pl.strength, start, pl.every, force)
    except KeyError as err:
        raise ReadError(f"thermo output lacks the strength check step {err}") from None
    if expected != step:
        raise ReadError(f"LIGGGHTS ended the diametral test at step {step}, the stop rule "
                        f"holds at step {expected}")
    new = plan(setup, pl.mode, settled_step, strength_end=step)
    return new, strength_record(pl.strength, start, step, reason, peak, dt=pl.dt,
                                simulator="liggghts")


def run(jobdir: Path, setup: dict[str, Any], options: RunOptions) -> dict[str, Any]:
    """Run a prepared job in LIGGGHTS; leave raw/ output; return the run info.

    Raises :class:`SimulationFailed` (reason and log) when LIGGGHTS exits non-zero,
    writes ``ERROR``, times out, or leaves missing, incomplete or non-finite output.
    """
    jobdir = Path(jobdir)
    start = start_record(setup, options)
    settled_step = None if start is None else int(start["step"])
    pl = plan(setup, options.mode, settled_step)
    model = mapping(setup)
    files = render(setup, pl, initial_atoms(jobdir, setup, options), model=model,
                   vtk=options.vtk)
    for name in _outputs(pl):
        (jobdir / name).unlink(missing_ok=True)
    lr.write_files(files, jobdir)
    if options.vtk:
        (jobdir / VTK_DIR).mkdir(exist_ok=True)
    log = jobdir / LOG
    info: dict[str, Any] = {
        "simulator_version": version("liggghts"),
        "wall_time": math.nan,
        "n_steps": pl.n_steps,
        "log": LOG,
        "deck": DECK,
        "mode": options.mode,
        "threads": 1,
        "liggghts_mapping": model.meta(
            wall_cohesion=setup["spec"]["interactions"]["wall_cohesion"]
        ),
    }
    started = time.perf_counter()
    outcome = run_liggghts(jobdir / DECK, jobdir, log=log, timeout=options.timeout)
    info["wall_time"] = time.perf_counter() - started
    check_run(outcome.returncode, log)
    missing = [n for n in _outputs(pl) if not (jobdir / n).exists()]
    if missing:
        raise SimulationFailed(f"LIGGGHTS left no {', '.join(missing)}", log=str(log))
    raw = jobdir / results.RAW_DIR
    try:
        columns = None
        if pl.strength is not None:
            columns = [*THERMO_COLUMNS.values(), *strength_deck.THERMO_COLUMNS.values()]
        blocks = parse_thermo(jobdir / THERMO_FILE, columns)
        record = start
        if pl.settle_loop:
            pl, record = _settled(blocks, pl, setup, log)
        elif start is None:  # settled for the fixed time
            record = _fixed_settling_record(blocks, pl, setup)
        test_record = None
        if _runs_strength(pl):
            pl, test_record = _strength_ended(blocks, pl, setup, log,
                                              None if record is None else int(record["step"]))
            states = parse_dump(jobdir / strength_deck.STRENGTH_DUMP)
            states = states[states["step"].isin(pl.grid)]
            states = states[list(STRENGTH_STATE_COLUMNS)].sort_values(["step", "id"])
        info["n_steps"] = pl.n_steps
        ts = timeseries_frame(blocks, pl)
        snaps = {n: snapshot_frame(parse_dump(jobdir / snapshot_dump(n))) for n in pl.snapshots}
        settled = (
            settled_frame(parse_dump(jobdir / SETTLED_DUMP), setup) if pl.mode == "settle" else None
        )
    except ReadError as err:
        raise SimulationFailed(f"unusable LIGGGHTS output: {err}", log=str(log)) from None
    values = ts[results.TIMESERIES_COLUMNS].to_numpy(float)
    if not np.isfinite(values).all():
        bad = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
        raise SimulationFailed(
            f"non-finite value in the LIGGGHTS output from t = "
            f"{ts['time'].iloc[bad]!r} s (timestep too large?)",
            log=str(log),
        )
    for name, frame in snaps.items():
        if not np.isfinite(frame.drop(columns="id").to_numpy(float)).all():
            raise SimulationFailed(f"non-finite value in snapshot {name}", log=str(log))
    write_text_atomic(raw / results.RAW_TIMESERIES, csv_text(ts))
    write_json_atomic(raw / SETTLING_FILE, record)
    info["settling"] = record
    for name, frame in snaps.items():
        write_text_atomic(results.snapshot_path(jobdir, name), csv_text(frame))
    if settled is not None:
        write_text_atomic(raw / SETTLED_FILE, csv_text(settled))
    if test_record is not None:
        write_text_atomic(raw / STRENGTH_STATES, csv_text(states.reset_index(drop=True)))
        write_json_atomic(raw / STRENGTH_FILE, test_record)
        info["strength"] = test_record
    full = pd.concat(blocks, ignore_index=True)
    for key, col in (
        ("rayleigh_fraction_max", "rayleigh_fraction"),
        ("skin_fraction_max", "skin_fraction"),
    ):
        vals = full[col].to_numpy(float)
        info[key] = float(np.nanmax(vals)) if np.isfinite(vals).any() else None
    return info
