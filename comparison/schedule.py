"""The punch schedule: start and end time of every process stage.

t = 0 is the start of the simulation, with the particles at their initial
packing. Stages, in order:

``settling``     particles settle under gravity; punches at rest
``compaction``   upper punch moves down at the punch speed to ``compaction_gap``
``retraction``   upper punch moves up at the same speed to ``retraction_gap``
``rest``         the matrix is removed at its start; the compact rests

Table 2's "total simulation time (compaction + ejection)" is the time from the
start of compaction to the end of the rest: (25 − 8 + 16 − 8) mm / v + 0.05 s,
i.e. 0.175 s at 0.2 m/s and 250.05 s at 0.0001 m/s.
"""

from __future__ import annotations

from dataclasses import dataclass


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
) -> Schedule:
    """Stage times from the punch travel and speed (all SI)."""
    if not (punch_speed > 0 and compaction_gap < initial_gap and compaction_gap < retraction_gap):
        raise ValueError("punch travel cannot happen with these gaps and speed")
    t0 = settling_time
    t1 = t0 + (initial_gap - compaction_gap) / punch_speed
    t2 = t1 + (retraction_gap - compaction_gap) / punch_speed
    t3 = t2 + rest_time
    return Schedule(
        (
            Stage("settling", 0.0, t0, 0.0),
            Stage("compaction", t0, t1, -punch_speed),
            Stage("retraction", t1, t2, punch_speed),
            Stage("rest", t2, t3, 0.0),
        )
    )


def steps(duration: float, dt: float) -> int:
    """Whole number of timesteps in ``duration`` (rounded to the nearest)."""
    return round(duration / dt)
