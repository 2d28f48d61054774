"""The punch schedule: start and end time of every process stage.

t = 0 is the start of the simulation, with the particles at their initial
packing. Stages, in order:

``settling``     particles settle under gravity; punches at rest
``compaction``   upper punch moves down at the punch speed to ``compaction_gap``
``retraction``   upper punch moves up at the same speed to ``retraction_gap``
``rest``         the matrix is removed at its start; the compact rests
``strength``     (with ``process.strength`` only) two platens close on the compact
                 across a diameter: the diametral test (:mod:`comparison.inputs.strength`);
                 the rest then lasts ``strength.start_time``

Table 2's "total simulation time (compaction + ejection)" is the time from the
start of compaction to the end of the rest: (25 − 8 + 16 − 8) mm / v + 0.05 s,
i.e. 0.175 s at 0.2 m/s and 250.05 s at 0.0001 m/s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparison.layout import SETTLING_FILE


@dataclass(frozen=True)
class Stage:
    """One stage: name, start and end time [s], upper punch velocity [m/s] (z)."""

    name: str
    start: float
    end: float
    punch_velocity: float

    @property
    def duration(self) -> float:
        """End minus start [s]."""
        return self.end - self.start


@dataclass(frozen=True)
class Schedule:
    """All stages of one job and the derived totals."""

    stages: tuple[Stage, ...]

    def stage(self, name: str) -> Stage:
        """The stage called ``name``."""
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(name)

    @property
    def end(self) -> float:
        """End of the simulation [s]."""
        return self.stages[-1].end

    @property
    def process_time(self) -> float:
        """Compaction + retraction + rest: Table 2's total simulation time [s]."""
        return self.end - self.stage("compaction").start

    @property
    def matrix_removal(self) -> float:
        """Time the matrix is removed [s]."""
        return self.stage("rest").start


def punch_schedule(
    *,
    settling_time: float,
    initial_gap: float,
    compaction_gap: float,
    retraction_gap: float,
    punch_speed: float,
    rest_time: float,
    strength_time: float | None = None,
) -> Schedule:
    """Stage times from the punch travel and speed (all SI); ``strength_time``: the
    longest duration of the diametral test after the rest (None: no test)."""
    if not (punch_speed > 0 and compaction_gap < initial_gap and compaction_gap < retraction_gap):
        raise ValueError("punch travel cannot happen with these gaps and speed")
    t0 = settling_time
    t1 = t0 + (initial_gap - compaction_gap) / punch_speed
    t2 = t1 + (retraction_gap - compaction_gap) / punch_speed
    t3 = t2 + rest_time
    stages = (
        Stage("settling", 0.0, t0, 0.0),
        Stage("compaction", t0, t1, -punch_speed),
        Stage("retraction", t1, t2, punch_speed),
        Stage("rest", t2, t3, 0.0),
    )
    if strength_time is not None:
        stages = (*stages, Stage("strength", t3, t3 + strength_time, 0.0))
    return Schedule(stages)


def steps(duration: float, dt: float) -> int:
    """Whole number of timesteps in ``duration`` (rounded to the nearest)."""
    return round(duration / dt)


# ---------------------------------------------------------------- settling


#: Settling protocols: a fixed time, or until the bed is at rest.
SETTLING_MODES = ("time", "rest")


@dataclass(frozen=True)
class SettlingPlan:
    """When settling may end, in steps from t = 0, and the rest criterion.

    ``until == "time"``: settling ends at ``max_step`` (``first_check`` is
    ``max_step`` too). ``until == "rest"``: the bed's kinetic energy (translational
    + rotational) is checked at ``first_check``, ``first_check + check_every``, ...;
    settling ends at the first check where it is at most ``kinetic_energy_threshold``
    [J], at the latest at ``max_step`` (a check step too).
    """

    until: str
    check_every: int
    first_check: int
    max_step: int
    kinetic_energy_threshold: float | None

    def check_steps(self) -> list[int]:
        """Every step at which the criterion is checked, in order."""
        if self.until == "time":
            return [self.max_step]
        return list(range(self.first_check, self.max_step + 1, self.check_every))

    def as_dict(self) -> dict[str, Any]:
        """The plan as plain data (setup.json's ``derived.settling``)."""
        return dict(until=self.until, check_every=self.check_every,
                    first_check=self.first_check, max_step=self.max_step,
                    kinetic_energy_threshold=self.kinetic_energy_threshold)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SettlingPlan:
        """Inverse of :meth:`as_dict`."""
        thr = d["kinetic_energy_threshold"]
        return cls(str(d["until"]), int(d["check_every"]), int(d["first_check"]),
                   int(d["max_step"]), None if thr is None else float(thr))


def settling_plan(
    *,
    dt: float,
    settling_time: float | None = None,
    until: str = "time",
    max_time: float | None = None,
    check_interval: float | None = None,
    min_time: float = 0.0,
    kinetic_energy_ratio: float | None = None,
    weight_times_diameter: float | None = None,
) -> SettlingPlan:
    """The settling plan of a process (all SI).

    The fixed protocol gives ``settling_time`` (or ``until="time"`` and
    ``max_time``). Until rest: checks every ``check_interval`` from the first
    check at or after ``min_time`` (and not before one check interval), threshold
    ``kinetic_energy_ratio x weight_times_diameter`` (sum over the particles of
    m_i |g| d_i [J]).
    """
    if settling_time is not None:
        n = steps(settling_time, dt)
        return SettlingPlan("time", n, n, n, None)
    if until not in SETTLING_MODES or max_time is None:
        raise ValueError(f"settling needs until in {SETTLING_MODES} and max_time")
    n_max = steps(max_time, dt)
    if until == "time":
        return SettlingPlan("time", n_max, n_max, n_max, None)
    if check_interval is None or kinetic_energy_ratio is None or weight_times_diameter is None:
        raise ValueError("settling until rest needs check_interval, kinetic_energy_ratio "
                         "and weight_times_diameter")
    every = steps(check_interval, dt)
    if every < 1 or n_max % every:
        raise ValueError(f"max_time {max_time!r} s is not a whole number of check intervals "
                         f"{check_interval!r} s")
    n_min = steps(min_time, dt)
    first = min(max(every, -(-n_min // every) * every), n_max)
    return SettlingPlan("rest", every, first, n_max,
                        kinetic_energy_ratio * weight_times_diameter)


def settling_end(plan: SettlingPlan, kinetic_energy: dict[int, float]) -> tuple[int, bool | None]:
    """Where settling ends, from the kinetic energy at the check steps.

    ``kinetic_energy`` maps steps to the bed's total kinetic energy [J] (at least
    every check step up to the end). Returns ``(step, at_rest)``: the first check
    step whose energy is at most the threshold and True, or ``max_step`` and False
    when none is; ``(max_step, None)`` for the fixed protocol. A check step missing
    from ``kinetic_energy`` before the end raises KeyError.
    """
    if plan.until == "time":
        return plan.max_step, None
    assert plan.kinetic_energy_threshold is not None
    for step in plan.check_steps():
        if kinetic_energy[step] <= plan.kinetic_energy_threshold:
            return step, True
    return plan.max_step, False


def shift_stages(stages: list[dict[str, Any]], settled_time: float) -> list[dict[str, Any]]:
    """A schedule (setup.json's ``derived.schedule``) with settling ending at ``settled_time``.

    Every later stage keeps its duration and moves by the difference, so stage
    boundaries, snapshot and contact-counting times all follow the settled time.
    """
    if not stages or stages[0]["name"] != "settling":
        raise ValueError("the schedule must start with the settling stage")
    shift = settled_time - float(stages[0]["end"])
    out = [dict(stages[0], end=settled_time)]
    for s in stages[1:]:
        out.append(dict(s, start=float(s["start"]) + shift, end=float(s["end"]) + shift))
    return out


def settling_record(
    plan: SettlingPlan,
    step: int,
    at_rest: bool | None,
    kinetic_energy: float | None,
    *,
    time: float,
    simulator: str,
    dt: float,
) -> dict[str, Any]:
    """raw/settling.json: how settling ended (the same keys from both codes).

    ``time`` is the row time of ``step`` (k x save_interval, as the timeseries
    writes it); ``at_rest`` is None for the fixed protocol.
    """
    return {
        "until": plan.until,
        "step": int(step),
        "time": float(time),
        "at_rest": at_rest,
        "kinetic_energy": None if kinetic_energy is None else float(kinetic_energy),
        "kinetic_energy_threshold": plan.kinetic_energy_threshold,
        "check_every": plan.check_every,
        "first_check_time": float(f"{plan.first_check * dt:.12g}"),
        "max_time": float(f"{plan.max_step * dt:.12g}"),
        "simulator": simulator,
    }


def settled_row_time(step: int, save_every: int, save_interval: float,
                     nominal_step: int, nominal_time: float) -> float:
    """Row time of the settling end: the nominal time when settling ran its planned
    length (the fixed protocol: the schedule stays exactly as prepared), else
    (step // save_every) x save_interval, the timeseries' time of that row."""
    if step == nominal_step:
        return nominal_time
    return (step // save_every) * save_interval


def settling_of(setup: dict[str, Any]) -> SettlingPlan:
    """The job's settling plan (setup.json's ``derived.settling``); a setup.json from
    before it settled for the fixed length of its settling stage."""
    derived = setup["derived"]
    if "settling" in derived:
        return SettlingPlan.from_dict(derived["settling"])
    first = derived["schedule"][0]
    n = steps(first["end"] - first["start"], float(setup["spec"]["timestep"]))
    return SettlingPlan("time", n, n, n, None)


def start_record(setup: dict[str, Any], initial_state: str | Path) -> dict[str, Any]:
    """A from_settled run's settling record: the initial state's ``settling.json`` (with
    ``source``), or, for a state without one, the planned end of settling.

    Raises ValueError (naming the file) for a settling.json that is not a record.
    """
    path = Path(initial_state).parent / SETTLING_FILE
    if path.is_file():
        try:
            record = dict(json.loads(path.read_text()))
            int(record["step"]), float(record["time"])
        except (ValueError, KeyError, TypeError) as err:
            raise ValueError(f"{path}: not a settling record: {err}") from None
        return {**record, "source": str(path)}
    sp = settling_of(setup)
    first = setup["derived"]["schedule"][0]
    return {**settling_record(sp, sp.max_step, None, None, time=float(first["end"]),
                              simulator="unknown", dt=float(setup["spec"]["timestep"])),
            "source": None}
