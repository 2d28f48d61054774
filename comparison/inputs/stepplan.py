"""The step plan of a job: on which step every stage starts and ends (standard library only).

Both simulators execute the same plan: :func:`step_plan` computes it once from a
job's ``setup.json`` (``spec`` and ``derived``), :mod:`comparison.jobs` writes it
into ``setup.json`` as ``derived.step_plan`` (sealed with the rest of the file), and
the LIGGGHTS deck (:mod:`comparison.liggghts`) and the YADE run
(:mod:`comparison.yade.plan`) read it back with :func:`step_plan_of`, which refuses a
stored plan the setup does not give. This module imports nothing outside the
standard library, :mod:`comparison.formats` and :mod:`comparison.inputs.schedule`, so it
loads inside YADE.

Rounding rule
-------------
Step n is t = n·dt from the start of settling. Settling ends at
``derived.settling.max_step`` (the fixed protocol's ``round(settling_time/dt)``), or,
settling until rest, at the check step where the bed was found at rest: known only
at run time. Every later stage therefore lasts a whole number of steps,
``round((end - start)/dt)`` of its ``derived.schedule`` times, and starts where the
previous one ended; the snapshots during the rest are ``round(t/dt)`` steps after
its start (``process.contact_times``). Stage boundaries and snapshots are offsets
from the end of settling, so they move with it and the two codes agree wherever
settling ends. (The absolute ``round(start/dt)`` of the stage times can differ from
this running sum by one step.) Output rows are at the multiples of
``save_every = round(save_interval/dt)``, which must be a whole number of steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from comparison.formats import MODES
from comparison.inputs.schedule import SettlingPlan, settling_of, steps
from comparison.inputs.strength import STAGE, StrengthPlan

#: The stages of a die-compaction job, in order.
STAGES = ("settling", "compaction", "retraction", "rest")
#: The stages of a job with the diametral test (``process.strength``).
STRENGTH_STAGES = (*STAGES, STAGE)
#: Relative tolerance on save_interval / dt being a whole number.
WHOLE_TOLERANCE = 1e-6


class StepPlanError(ValueError):
    """A job whose times do not make a step plan; ``key`` names the setup key at fault."""

    def __init__(self, message: str, key: str) -> None:
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class StepPlan:
    """Step numbers of one job, computed once (:func:`step_plan`).

    ``stages`` lists the stages after settling with their lengths in steps;
    ``snapshots`` each snapshot with its step counted from the end of settling.
    ``settling`` says where settling may end (its planned end is ``max_step``).
    The methods taking ``settled`` give absolute steps for a settling that ended
    at step ``settled`` (None: the planned end).
    """

    dt: float
    save_interval: float
    save_every: int
    settling: SettlingPlan
    stages: tuple[tuple[str, int], ...]
    snapshots: tuple[tuple[str, int], ...]
    #: the diametral test (``derived.strength``), None without one
    strength: StrengthPlan | None = None

    def settled_step(self, settled: int | None = None) -> int:
        """The step settling ends at: ``settled``, or the planned ``settling.max_step``."""
        return self.settling.max_step if settled is None else int(settled)

    def stage_steps(self, settled: int | None = None) -> dict[str, tuple[int, int]]:
        """Every stage's (first, last) step, settling included."""
        end = self.settled_step(settled)
        out = {"settling": (0, end)}
        for name, n in self.stages:
            out[name] = (end, end + n)
            end += n
        return out

    def snapshot_steps(self, settled: int | None = None) -> dict[str, int]:
        """Every snapshot's step."""
        end = self.settled_step(settled)
        return {name: end + offset for name, offset in self.snapshots}

    def strength_checks(self, settled: int | None = None) -> list[int]:
        """The steps at which the diametral test's stop is checked (none without one)."""
        if self.strength is None:
            return []
        start = self.stage_steps(settled)[STAGE][0]
        return self.strength.check_steps(start, self.save_every)

    def last_step(self, settled: int | None = None) -> int:
        """The last step of the job (end of the rest, or the diametral test's latest end)."""
        return self.settled_step(settled) + sum(n for _, n in self.stages)

    def span(self, mode: str, settled: int | None = None) -> tuple[int, int]:
        """(first, last) step a run in ``mode`` covers."""
        if mode not in MODES:
            raise StepPlanError(f"unknown run mode {mode!r}; allowed: {', '.join(MODES)}",
                                key="mode")
        end = self.settled_step(settled)
        if mode == "settle":
            return 0, end
        if mode == "from_settled":
            return end, self.last_step(settled)
        return 0, self.last_step(settled)

    def run_snapshots(self, mode: str, settled: int | None = None) -> dict[str, int]:
        """The snapshots a run in ``mode`` writes (those within its span), by step."""
        first, last = self.span(mode, settled)
        return {k: s for k, s in self.snapshot_steps(settled).items() if first <= s <= last}

    def save_steps(self, first: int, last: int) -> range:
        """Output steps in [first, last]: the multiples of ``save_every``."""
        start = -(-first // self.save_every) * self.save_every
        return range(start, last + 1, self.save_every)

    def as_dict(self) -> dict[str, Any]:
        """The plan as plain data (``setup.json``'s ``derived.step_plan``)."""
        return {
            "dt": self.dt,
            "save_interval": self.save_interval,
            "save_every": self.save_every,
            "settling": self.settling.as_dict(),
            "stages": [{"name": n, "steps": k} for n, k in self.stages],
            "snapshots": [{"name": n, "after_settling": k} for n, k in self.snapshots],
            **({} if self.strength is None else {"strength": self.strength.as_dict()}),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StepPlan:
        """Inverse of :meth:`as_dict`."""
        return cls(
            float(d["dt"]),
            float(d["save_interval"]),
            int(d["save_every"]),
            SettlingPlan.from_dict(d["settling"]),
            tuple((str(s["name"]), int(s["steps"])) for s in d["stages"]),
            tuple((str(s["name"]), int(s["after_settling"])) for s in d["snapshots"]),
            None if d.get("strength") is None else StrengthPlan.from_dict(d["strength"]),
        )


def step_plan(setup: dict[str, Any]) -> StepPlan:
    """Compute the step plan of ``setup`` (the rounding rule of the module doc).

    Raises :class:`StepPlanError` for a schedule that is not settling, compaction,
    retraction, rest (and strength, with ``derived.strength``); a settling plan
    (``derived.settling``) that does not end with the schedule's settling stage; a save
    interval that is not a whole number of steps; or contact times outside the rest stage.
    """
    spec, derived = setup["spec"], setup["derived"]
    dt = float(spec["timestep"])
    process = spec["process"]
    save_interval = float(process["save_interval"])
    ratio = save_interval / dt
    every = round(ratio)
    if every < 1 or abs(ratio - every) > WHOLE_TOLERANCE * ratio:
        raise StepPlanError(
            f"save_interval {save_interval!r} s is not a whole number of timesteps {dt!r} s",
            key="process.save_interval",
        )
    schedule = derived["schedule"]
    names = tuple(s["name"] for s in schedule)
    strength = derived.get("strength")
    if names != (STAGES if strength is None else STRENGTH_STAGES):
        raise StepPlanError(f"unexpected schedule stages {list(names)}", key="derived.schedule")
    settling = settling_of(setup)
    planned = steps(schedule[0]["end"] - schedule[0]["start"], dt)
    if settling.max_step != planned:
        raise StepPlanError(
            f"derived.settling ends at step {settling.max_step}, the schedule's settling "
            f"stage at step {planned}",
            key="derived.settling",
        )
    lengths = tuple((s["name"], steps(s["end"] - s["start"], dt)) for s in schedule[1:])
    n = dict(lengths)
    rest0 = n["compaction"] + n["retraction"]  # the rest's first step after settling
    t1, t2 = (steps(t, dt) for t in process["contact_times"])
    if not 0 <= t1 <= t2 <= n["rest"]:
        raise StepPlanError("contact_times must lie within the rest stage",
                            key="process.contact_times")
    snapshots = (
        ("compaction_start", 0),
        ("max_compaction", n["compaction"]),
        ("removal_t1", rest0 + t1),
        ("removal_t2", rest0 + t2),
        ("final", rest0 + n["rest"]),
    )
    test = None if strength is None else StrengthPlan.from_dict(strength)
    if test is not None:
        if n[STAGE] != test.max_steps:
            raise StepPlanError(f"the schedule's strength stage lasts {n[STAGE]} steps, "
                                f"derived.strength {test.max_steps}", key="derived.strength")
        if test.first_check + every > test.max_steps:
            raise StepPlanError("the diametral test ends before its first check: the "
                                "platens close the clearance in about all of its time",
                                key="process.strength.max_strain")
    return StepPlan(dt, save_interval, every, settling, lengths, snapshots, test)


def step_plan_of(setup: dict[str, Any]) -> StepPlan:
    """The plan a job runs: ``derived.step_plan`` as prepared (a setup.json from before it
    existed: the plan :func:`step_plan` computes).

    A stored plan that is not the one the setup's timestep and times give (a setup.json
    edited after prepare) raises :class:`StepPlanError`: no code runs steps that
    disagree with the spec.
    """
    computed = step_plan(setup)
    stored = setup["derived"].get("step_plan")
    if stored is not None and StepPlan.from_dict(stored) != computed:
        raise StepPlanError(
            "derived.step_plan does not match the timestep and stage times of the setup "
            "(setup.json edited after prepare?)",
            key="derived.step_plan",
        )
    return computed


def with_step_plan(setup: dict[str, Any]) -> dict[str, Any]:
    """``setup`` with ``derived.step_plan`` (re)computed from its spec and derived times."""
    derived = {k: v for k, v in setup["derived"].items() if k != "step_plan"}
    plan = step_plan({**setup, "derived": derived})
    return {**setup, "derived": {**derived, "step_plan": plan.as_dict()}}
