"""Hold one compacted state in both codes and watch whether its spin grows.

``cohesion-study hold JOBDIR --gap G [--state FILE] [--timestep DT | --ratio X]
[--steps N] [--rest-steps M] --out DIR`` (:func:`run`) takes a state as
``cohesion-study frozen`` does (the job's snapshot at the gap, or a state file), with
the upper punch at the gap and both punches held, and lets each code integrate it:
first ``M`` steps at half the predicted timestep limit, where the state comes to rest
and builds its contact histories, then ``N`` steps at ``DT`` (the job's timestep, or
``X`` times the limit). It checks the linear prediction of
:mod:`comparison.measure.results.limit` against both codes: below the limit the
state stays at rest, above it the rotational kinetic energy grows from round-off at
the predicted rate until the codes' nonlinearities (sliding, contacts opening) stop it.

``DIR/hold.json``: the predicted limit and growth per step (of the state at rest,
from LIGGGHTS's), and per code the energies at the start and end of the hold, the
fitted growth, the saturation level (median rotational energy of the last half) and
the punch force; ``DIR/hold.csv`` the energy series of both codes. Exit 0 when both
codes grow or stay at rest as predicted, 1 when one does not or a simulator fails,
2 on bad input.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison import simulators
from comparison.backends import load_setup
from comparison.config.errors import InputError, ReadError, SimulationFailed
from comparison.diagnostics.frozen.runs import deck_at_gap, run_deck, run_script
from comparison.diagnostics.frozen.state import state_at_gap, state_csv
from comparison.io import finite, write_json_atomic, write_text_atomic
from comparison.liggghts import io as lio
from comparison.measure.results import limit as lim
from comparison.targets import HOLD
from comparison.yade.frozen import HOLD_COLUMNS, HOLD_EVERY

HOLD_JSON = "hold.json"
HOLD_CSV = "hold.csv"
STATE_FILE = "state.csv"
#: The rest steps run at this fraction of the predicted limit.
REST_FRACTION = 0.5
LIGGGHTS_ENERGY_FILE = "hold_energy.txt"
LIGGGHTS_REST_DUMP = "hold_rest.dump"


@dataclass(frozen=True)
class Options:
    """What one hold does (see the module doc)."""

    gap: float
    state: Path | None = None
    timestep: float | None = None
    ratio: float | None = None
    steps: int = 2000
    rest_steps: int = 4000
    timeout: float = 3600.0


def growth_fit(steps: np.ndarray, energy: np.ndarray) -> float | None:
    """Growth of the amplitude per step (half that of the energy) over the first stretch
    where the energy rises from 1e3 above its floor to 1e3 below its peak; None when it
    does not rise that far."""
    steps, energy = np.asarray(steps, float), np.asarray(energy, float)
    good = np.isfinite(energy) & (energy > 0.0)
    if good.sum() < 3:
        return None
    log = np.log(energy[good])
    x = steps[good]
    peak = int(np.argmax(log))
    floor = float(np.min(log[: peak + 1]))
    lo, hi = floor + math.log(1e3), float(log[peak]) - math.log(1e3)
    if hi <= lo:
        return None
    start = int(np.argmax(log >= lo))
    end = start + int(np.argmax(log[start:] >= hi))
    if end - start < 2:
        return None
    return float(0.5 * np.polyfit(x[start:end + 1], log[start:end + 1], 1)[0])


def summary(series: pd.DataFrame) -> dict[str, Any]:
    """One code's hold: energies at start and end, growth, saturation, verdict."""
    rot = series["kinetic_energy_rotational"].to_numpy(float)
    start = max(float(rot[0]), 1e-300)
    rate = growth_fit(series["step"].to_numpy(), rot)
    return {
        "rotational_start": float(rot[0]),
        "rotational_end": float(rot[-1]),
        "rotational_peak": float(np.max(rot)),
        "translational_end": float(series["kinetic_energy_translational"].iloc[-1]),
        "growth_per_step": rate,
        "saturation": float(np.median(rot[len(rot) // 2:])),
        # grown: a million-fold, exponentially (round-off near zero rises by as much)
        "grew": bool(np.max(rot) > HOLD["grown"] * start and rate is not None
                     and rate > lim.GROWING),
    }


def run(jobdir: Path, out: Path, options: Options) -> dict[str, Any]:
    """Hold the state in both codes; write hold.json and hold.csv."""
    if options.steps < HOLD_EVERY or options.rest_steps < 0:
        raise InputError(f"--steps must be >= {HOLD_EVERY} and --rest-steps >= 0 (got "
                         f"{options.steps}, {options.rest_steps})", key="--steps")
    for key, value in (("--timestep", options.timestep), ("--ratio", options.ratio)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise InputError(f"{key} must be positive (got {value!r})", key=key)
    jobdir, out = Path(jobdir).resolve(), Path(out).resolve()
    setup = load_setup(jobdir)
    spec = setup["spec"]
    state, source = state_at_gap(jobdir, setup, options.gap, options.state)
    before = lim.timestep_limit(lim.network_of(state, setup, options.gap))
    if before is None:
        raise InputError("the state has no contact: nothing limits the timestep",
                         file=source, fix="take a compacted state (the max_compaction snapshot)")
    rest_dt = REST_FRACTION * before.timestep_limit
    if options.ratio is not None:
        dt = options.ratio * before.timestep_limit
    else:
        dt = float(options.timestep or spec["timestep"])
    out.mkdir(parents=True, exist_ok=True)
    state_file = out / STATE_FILE
    write_text_atomic(state_file, state_csv(state))
    run_args = {"gap": options.gap, "rest_steps": options.rest_steps, "rest_dt": rest_dt,
                "steps": options.steps, "dt": dt, "timeout": options.timeout}
    series_l, rest_l, force_l = _liggghts(jobdir, setup, state_file, out / "liggghts",
                                          **run_args)
    series_y, force_y = _yade(jobdir, state_file, out / "yade", **run_args)
    common = sorted(set(series_l["step"]) & set(series_y["step"]))
    series_l = series_l[series_l["step"].isin(common)].reset_index(drop=True)
    series_y = series_y[series_y["step"].isin(common)].reset_index(drop=True)
    # the rest positions with the state's own densities and materials
    at_rest = rest_l.merge(state[["id", "density", "material"]], on="id")
    net = lim.network_of(at_rest, setup, options.gap)
    rest_limit = lim.timestep_limit(net) or before
    predicted = lim.growth_rate(net, dt)
    codes = {"liggghts": {**summary(series_l), "punch_force": force_l},
             "yade": {**summary(series_y), "punch_force": force_y}}
    grows = predicted > lim.GROWING
    checks = {}
    for code, s in codes.items():
        rate = s["growth_per_step"]
        checks[code] = {
            "as_predicted": s["grew"] == grows,
            "rate_as_predicted": None if not grows or rate is None
            else bool(predicted / HOLD["rate_factor"] <= rate
                      <= predicted * HOLD["rate_factor"]),
        }
    passed = all(c["as_predicted"] and c["rate_as_predicted"] is not False
                 for c in checks.values())
    report = {
        "job": str(jobdir), "job_id": setup.get("job_id"), "law": spec["law"],
        "state": source, "gap": options.gap, "n_particles": len(state),
        "timestep": dt, "rest_timestep": rest_dt, "rest_steps": options.rest_steps,
        "steps": options.steps,
        "predicted": {"timestep_limit": rest_limit.timestep_limit,
                      "timestep_limit_of_the_state": before.timestep_limit,
                      "ratio": dt / rest_limit.timestep_limit,
                      "growth_per_step": predicted, "grows": grows},
        **codes, "checks": checks, "passed": passed,
        "versions": {"yade": simulators.version("yade"),
                     "liggghts": simulators.version("liggghts")},
    }
    table = pd.concat([series_l.assign(code="liggghts"), series_y.assign(code="yade")])
    write_text_atomic(out / HOLD_CSV, table.to_csv(index=False, float_format="%.10g"))
    write_json_atomic(out / HOLD_JSON, finite(report))
    return report


def _liggghts(jobdir: Path, setup: dict[str, Any], state_file: Path, workdir: Path, *,
              gap: float, rest_steps: int, rest_dt: float, steps: int, dt: float,
              timeout: float) -> tuple[pd.DataFrame, pd.DataFrame, float]:
    """The LIGGGHTS hold: (energy series, state after the rest steps, final punch force)."""
    atoms = lio.atoms_from_settled(state_file, setup)
    commands = (
        f"timestep        {rest_dt!r}",
        f"run             {rest_steps}",
        f"write_dump      all custom {LIGGGHTS_REST_DUMP} id radius x y z vx vy vz "
        'modify sort id format "%d' + " %.17g" * 7 + '"',
        f"timestep        {dt!r}",
        "variable        hold_step equal step",
        "variable        hold_ke equal c_ke",
        "variable        hold_erot equal c_erot",
        f'fix             hold_energy all print {HOLD_EVERY} "${{hold_step}} ${{hold_ke}} '
        f'${{hold_erot}}" file {LIGGGHTS_ENERGY_FILE} screen no',
        f"run             {steps}",
    )
    notes = ["cohesion-study hold: the compaction deck with the upper punch held at the gap,",
             f"{rest_steps} steps at {rest_dt:.4g} s to rest, then {steps} at {dt:.4g} s"]
    files = deck_at_gap(setup, atoms, gap, commands, die=True, gravity=True,
                        heading="hold: punches at rest", title="held state", notes=notes)
    log = run_deck(jobdir, workdir, files, (LIGGGHTS_ENERGY_FILE, LIGGGHTS_REST_DUMP), timeout)
    try:
        raw = pd.read_csv(workdir / LIGGGHTS_ENERGY_FILE, sep=r"\s+", comment="#",
                          header=None, names=HOLD_COLUMNS)
        rest = lio.parse_dump(workdir / LIGGGHTS_REST_DUMP)
        thermo = pd.concat(lio.parse_thermo(workdir / lio.THERMO_FILE), ignore_index=True)
    except (ReadError, OSError, ValueError) as err:
        raise SimulationFailed(f"unusable LIGGGHTS output: {err}", log=str(log)) from None
    raw["step"] -= rest_steps
    return raw, rest, float(thermo["upper_punch_fz"].iloc[-1])


def _yade(jobdir: Path, state_file: Path, workdir: Path, *, gap: float, rest_steps: int,
          rest_dt: float, steps: int, dt: float, timeout: float) -> tuple[pd.DataFrame, float]:
    """The YADE hold: (energy series, final punch force)."""
    log = run_script(jobdir, state_file, workdir, gap,
                     ["--hold", str(steps), "--rest-steps", str(rest_steps),
                      "--rest-timestep", repr(rest_dt), "--timestep", repr(dt)], timeout)
    try:
        series = pd.read_csv(workdir / "yade_hold.csv")
        info = json.loads((workdir / "yade_hold.json").read_text())
    except (OSError, ValueError) as err:
        raise SimulationFailed(f"unusable YADE output: {err}", log=str(log)) from None
    return series[HOLD_COLUMNS], float(info["punch_force"])

