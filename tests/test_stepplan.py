"""The one step plan (comparison.inputs.stepplan) and both simulators executing it.

The YADE run's plan (:mod:`comparison.yade.plan`, pure) is run here against the
LIGGGHTS backend's: the test fails if the YADE side derives its steps in any other way.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from comparison import formats
from comparison import jobs as J
from comparison.backends import BACKENDS, Backend, backend
from comparison.config.errors import InputError
from comparison.config.study import load_study
from comparison.diagnostics.converge import refined_setup
from comparison.inputs import stepplan
from comparison.liggghts.plan import plan as liggghts_plan
from comparison.yade import plan as yade_plan
from comparison.yade.exits import InputProblem

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "configs" / "study_2018.yaml"
YADE = {"plan": yade_plan.plan, "stage_at": yade_plan.stage_at}


def table2_setups() -> list[dict[str, Any]]:
    """One setup.json per distinct step-plan input among all jobs of the 2018 study
    (every setup of Table 2, every PSD, every law)."""
    out: dict[str, dict[str, Any]] = {}
    for job in J.expand(load_study(STUDY)):
        setup = J.resolved_setup(job)
        spec, derived = setup["spec"], setup["derived"]
        key = json.dumps([spec["timestep"], spec["process"], derived["schedule"],
                          derived["settling"]], sort_keys=True)
        out.setdefault(key, setup)
    return list(out.values())


SETUPS = table2_setups()


def settled_steps(setup: dict[str, Any]) -> list[int | None]:
    """The planned end of settling and, settling until rest, every check step."""
    sp = stepplan.step_plan_of(setup).settling
    return [None, *sp.check_steps()[:: max(1, len(sp.check_steps()) // 5)], sp.max_step]


def test_the_study_covers_every_table2_setup_and_psd():
    jobs = list(J.expand(load_study(STUDY)))
    assert {j.psd for j in jobs} >= {"MP", "UD", "ND"}
    assert len(SETUPS) > 10


@pytest.mark.parametrize("setup", SETUPS, ids=lambda s: s["job_id"])
def test_both_simulators_start_and_end_every_stage_on_the_same_step(setup):
    assert setup["derived"]["step_plan"] == stepplan.step_plan(setup).as_dict()
    for settled in settled_steps(setup):
        for mode in formats.MODES:
            if mode == "from_settled" and settled is None:
                continue
            lig = liggghts_plan(setup, mode, settled)
            yade = YADE["plan"](setup, mode, settled)
            assert {s["name"]: (s["first"], s["last"]) for s in yade["stages"]} == lig.stages
            assert yade["snapshots"] == lig.snapshots
            assert (yade["start"], yade["end"]) == (lig.first_step, lig.last_step)
            assert sorted(yade["saves"]) == lig.grid.tolist()
            assert yade["save_every"] == lig.every and yade["dt"] == lig.dt
            assert yade["removal"] == lig.stages["rest"][0]
            # the YADE loop's stage of a step: the LIGGGHTS deck's run of that step
            for name, (first, last) in lig.stages.items():
                if first < last:
                    assert YADE["stage_at"](yade["stages"], first)["name"] == name
                    assert YADE["stage_at"](yade["stages"], last - 1)["name"] == name


def test_stage_lengths_are_the_rounded_durations_and_follow_the_settled_step():
    setup = SETUPS[0]
    sp = stepplan.step_plan(setup)
    dt = setup["spec"]["timestep"]
    sched = {s["name"]: s for s in setup["derived"]["schedule"]}
    for name, n in sp.stages:
        assert n == round((sched[name]["end"] - sched[name]["start"]) / dt)
    planned = sp.stage_steps()
    early = sp.stage_steps(sp.settling.first_check)
    shift = sp.settling.max_step - sp.settling.first_check
    assert planned["settling"] == (0, sp.settling.max_step)
    for name in ("compaction", "retraction", "rest"):
        assert early[name] == (planned[name][0] - shift, planned[name][1] - shift)
    assert sp.last_step() == planned["rest"][1]
    assert sp.snapshot_steps()["final"] == sp.last_step()
    assert stepplan.StepPlan.from_dict(json.loads(json.dumps(sp.as_dict()))) == sp


def test_a_stage_the_absolute_rule_would_lengthen_runs_the_same_on_both_sides():
    """Stage times off the step grid: settling ends 0.4 dt past a step and compaction
    lasts 0.3 dt more than whole steps. The absolute rule (round(start/dt) ..
    round(end/dt), the YADE script's old one) makes compaction a step longer than
    round(duration/dt); both sides run the plan's length."""
    setup = json.loads(json.dumps(SETUPS[0]))
    dt = setup["spec"]["timestep"]
    stages = setup["derived"]["schedule"]
    for i, s in enumerate(stages[1:], 1):
        s["start"] += (0.4 if i == 1 else 0.7) * dt
        s["end"] += 0.7 * dt
    setup = stepplan.with_step_plan(setup)
    compaction = stages[1]
    absolute = round(compaction["end"] / dt) - round(compaction["start"] / dt)
    n = dict(stepplan.step_plan_of(setup).stages)["compaction"]
    assert n == round((compaction["end"] - compaction["start"]) / dt) == absolute - 1
    lig = liggghts_plan(setup, "full")
    yade = YADE["plan"](setup, "full")
    assert {s["name"]: (s["first"], s["last"]) for s in yade["stages"]} == lig.stages
    assert lig.stages["compaction"][1] - lig.stages["compaction"][0] == n


def test_old_setups_compute_the_plan_and_refined_setups_recompute_it():
    setup = json.loads(json.dumps(SETUPS[0]))
    stored = setup["derived"].pop("step_plan")
    assert stepplan.step_plan_of(setup).as_dict() == stored
    finer = refined_setup(SETUPS[0], 2)  # the convergence study's dt / 2
    plan = stepplan.step_plan_of(finer)
    assert plan.save_every == 2 * stored["save_every"]
    assert plan.stages == tuple((s["name"], 2 * s["steps"]) for s in stored["stages"])


def test_a_stored_plan_the_setup_does_not_give_is_refused():
    """A setup.json edited after prepare (here its timestep) runs nowhere."""
    setup = json.loads(json.dumps(SETUPS[0]))
    setup["spec"]["timestep"] /= 2
    setup["derived"]["settling"] = {
        **setup["derived"]["settling"],
        **{k: 2 * setup["derived"]["settling"][k] for k in ("check_every", "first_check",
                                                            "max_step")},
    }
    with pytest.raises(stepplan.StepPlanError) as err:
        stepplan.step_plan_of(setup)
    assert err.value.key == "derived.step_plan"
    with pytest.raises(InputError, match="edited after prepare"):
        liggghts_plan(setup, "full")
    with pytest.raises(InputProblem, match="edited after prepare"):
        YADE["plan"](setup, "full")
    assert stepplan.step_plan_of(stepplan.with_step_plan(setup)).dt == setup["spec"]["timestep"]


def test_a_settling_plan_off_the_schedule_is_refused():
    setup = json.loads(json.dumps(SETUPS[0]))
    setup["derived"]["settling"]["max_step"] += setup["derived"]["settling"]["check_every"]
    with pytest.raises(stepplan.StepPlanError) as err:
        stepplan.step_plan(setup)
    assert err.value.key == "derived.settling"


@pytest.mark.parametrize(
    ("process", "key"),
    [({"save_interval": 1.5e-6}, "process.save_interval"),
     ({"contact_times": [0.0, 1.0]}, "process.contact_times")],
)
def test_bad_times_are_refused_by_both_sides(process, key):
    setup = json.loads(json.dumps(SETUPS[0]))
    del setup["derived"]["step_plan"]
    setup["spec"]["process"].update(process)
    with pytest.raises(stepplan.StepPlanError) as err:
        stepplan.step_plan(setup)
    assert err.value.key == key
    with pytest.raises(InputError):
        liggghts_plan(setup, "full")
    with pytest.raises(InputProblem):
        YADE["plan"](setup, "full")


def test_both_backends_satisfy_the_contract():
    for simulator, name in BACKENDS.items():
        module = backend(simulator)
        assert module.__name__ == name
        assert isinstance(module, Backend)
    with pytest.raises(InputError, match="unknown simulator"):
        backend("lammps")
