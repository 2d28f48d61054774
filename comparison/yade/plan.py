"""The plan of one YADE compaction run: the steps of every event, pure arithmetic.

Every step number is the job's step plan (``setup.json``'s ``derived.step_plan``,
:func:`comparison.inputs.stepplan.step_plan_of`), the one LIGGGHTS's deck runs too
(:mod:`comparison.liggghts.plan`): stage boundaries, save steps, snapshot steps. The
stage loop (:mod:`comparison.yade.stages`) runs the steps between consecutive events
and acts at each.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from comparison.formats import SNAPSHOTS
from comparison.inputs.schedule import start_record as schedule_start_record
from comparison.inputs.stepplan import StepPlanError, step_plan_of
from comparison.yade.exits import InputProblem


def plan(setup: dict[str, Any], mode: str, settled_step: int | None = None) -> dict[str, Any]:
    """Steps of every event of a run in ``mode``: stage boundaries, saves, snapshots.

    ``settled_step``: where settling ended (a from_settled run's start, or what a run
    that settles until rest found); every later stage moves with it. None: the
    planned end of settling (``settling.max_step``). Keys: ``dt``, ``save_interval``,
    ``start``, ``end``, ``save_every``, ``saves`` (set of steps), ``snapshots`` (name
    -> step), ``stages`` (name, punch_velocity, first, last), ``removal`` (the step
    the matrix goes), ``events`` (sorted steps to stop at), ``settling`` (the
    :class:`~comparison.inputs.schedule.SettlingPlan`) and ``settle_loop`` (settle
    until rest first, then replan with the settled step).
    """
    try:
        sp = step_plan_of(setup)
        start, end = sp.span(mode, settled_step)
    except StepPlanError as err:
        raise InputProblem(str(err)) from None
    bounds = sp.stage_steps(settled_step)
    stages = [
        dict(name=s["name"], punch_velocity=s["punch_velocity"],
             first=bounds[s["name"]][0], last=bounds[s["name"]][1])
        for s in setup["derived"]["schedule"]
    ]
    assert tuple(sp.snapshot_steps()) == SNAPSHOTS, (
        "snapshot names out of step with comparison.formats"
    )
    snapshots = sp.run_snapshots(mode, settled_step)
    saves = sp.save_steps(start, end)
    events = sorted(
        {
            start,
            end,
            *saves,
            *snapshots.values(),
            *(s["first"] for s in stages if start <= s["first"] <= end),
        }
    )
    return {
        "dt": sp.dt,
        "save_interval": sp.save_interval,
        "start": start,
        "end": end,
        "save_every": sp.save_every,
        "saves": set(saves),
        "snapshots": snapshots,
        "stages": stages,
        "removal": bounds["rest"][0],
        "strength_start": bounds["strength"][0] if "strength" in bounds else None,
        "events": events,
        "settling": sp.settling,
        "settle_loop": sp.settling.until == "rest" and mode != "from_settled"
        and settled_step is None,
    }


def stage_at(stages: list[dict[str, Any]], step: int) -> dict[str, Any]:
    """The stage a step starting at ``step`` belongs to (the last one past the end)."""
    for s in stages:
        if s["first"] <= step < s["last"]:
            return s
    return stages[-1]


def start_record(setup: dict[str, Any], initial_state: Path) -> dict[str, Any]:
    """A from_settled run's settling record (:func:`comparison.inputs.schedule.start_record`)."""
    try:
        return schedule_start_record(setup, initial_state)
    except ValueError as err:
        raise InputProblem(str(err)) from None
