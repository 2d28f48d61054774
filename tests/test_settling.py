"""Settling that ends when the bed is at rest (``process.settling``).

Pure functions (the plan, where settling ends, the shifted schedule), the study
key's validation and ids, the shared settle's key, and real tiny runs: LIGGGHTS and
YADE stop settling before ``max_time`` when the criterion holds, stop at ``max_time``
and say so when it cannot, and a shared bed's recorded settling time is where both
codes' compaction starts.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
from conftest import FIXED_SETTLING, TEMPLATE, assert_located, fixed_settling
from tiny import tiny_study

from comparison import jobs as J
from comparison.backends import RunOptions, load_setup, run_job, settle_key
from comparison.config.errors import InputError
from comparison.config.sections import REST_KINETIC_ENERGY_RATIO
from comparison.config.study import load_study
from comparison.inputs.schedule import (
    SettlingPlan,
    punch_schedule,
    settled_row_time,
    settling_end,
    settling_plan,
    shift_stages,
)
from comparison.measure import results

ROOT = Path(__file__).resolve().parent.parent
PARITY = ROOT / "configs" / "parity.yaml"

# ------------------------------------------------------------------ pure functions


def test_fixed_settling_plan_ends_at_the_settling_time():
    sp = settling_plan(dt=2e-6, settling_time=0.1)
    assert (sp.until, sp.max_step, sp.check_steps()) == ("time", 50000, [50000])
    assert settling_end(sp, {}) == (50000, None)


def test_rest_plan_checks_from_the_first_interval_at_or_after_min_time():
    sp = settling_plan(dt=2e-6, until="rest", max_time=0.2, check_interval=0.005,
                       min_time=0.021, kinetic_energy_ratio=1e-4, weight_times_diameter=2.0)
    assert sp.check_every == 2500 and sp.max_step == 100000
    assert sp.first_check == 12500  # 0.025 s: the first multiple of 5 ms after 0.021 s
    assert sp.check_steps()[:2] == [12500, 15000] and sp.check_steps()[-1] == 100000
    assert sp.kinetic_energy_threshold == pytest.approx(2e-4)
    no_min = settling_plan(dt=2e-6, until="rest", max_time=0.2, check_interval=0.005,
                           min_time=0.0, kinetic_energy_ratio=1e-4, weight_times_diameter=2.0)
    assert no_min.first_check == 2500  # never at t = 0, when a poured bed is still at rest
    assert SettlingPlan.from_dict(sp.as_dict()) == sp
    with pytest.raises(ValueError, match="whole number of check intervals"):
        settling_plan(dt=2e-6, until="rest", max_time=0.2012, check_interval=0.005,
                      kinetic_energy_ratio=1e-4, weight_times_diameter=2.0)


def test_settling_ends_at_the_first_check_at_rest_else_at_max():
    sp = SettlingPlan("rest", 10, 20, 50, 1.0)
    # at rest at step 40 (exactly the threshold counts), not at 20 or 30
    assert settling_end(sp, {20: 5.0, 30: 1.5, 40: 1.0, 50: 0.1}) == (40, True)
    # later checks are not needed once it is at rest
    assert settling_end(sp, {20: 0.5}) == (20, True)
    # never at rest: the last check, flagged
    assert settling_end(sp, {20: 5.0, 30: 4.0, 40: 3.0, 50: 2.0}) == (50, False)
    with pytest.raises(KeyError):
        settling_end(sp, {20: 5.0, 40: 0.1})  # the check at 30 is missing


def test_shift_stages_keeps_durations_and_moves_everything_after_settling():
    sched = punch_schedule(settling_time=0.2, initial_gap=0.025, compaction_gap=0.008,
                           retraction_gap=0.016, punch_speed=0.5, rest_time=0.05)
    stages = [dict(name=s.name, start=s.start, end=s.end, punch_velocity=s.punch_velocity)
              for s in sched.stages]
    moved = shift_stages(stages, 0.135)
    assert moved[0]["start"] == 0.0 and moved[0]["end"] == 0.135
    assert moved[1]["start"] == 0.135
    for a, b in zip(stages[1:], moved[1:], strict=True):
        assert b["end"] - b["start"] == pytest.approx(a["end"] - a["start"], abs=1e-15)
        assert b["start"] == pytest.approx(a["start"] - 0.065, abs=1e-15)
        assert b["punch_velocity"] == a["punch_velocity"]
    assert shift_stages(stages, 0.2) == stages  # settled at max_time: nothing moves


def test_settled_row_time_is_the_timeseries_time():
    assert settled_row_time(67500, 500, 0.001, 100000, 0.2) == 0.135
    assert settled_row_time(100000, 500, 0.001, 100000, 0.2) == 0.2  # the nominal end


def test_settled_setup_moves_matrix_removal_with_the_record(tmp_path):
    setup = json.loads((ROOT / "tests" / "data" / "liggghts" / "setup.json").read_text())
    assert results.settled_setup(tmp_path, setup) is setup  # no record: unchanged
    (tmp_path / "raw").mkdir()
    (tmp_path / "raw" / "settling.json").write_text(json.dumps({"time": 0.007, "step": 3500}))
    moved = results.settled_setup(tmp_path, setup)
    removal = setup["derived"]["matrix_removal_time"]
    assert moved["derived"]["matrix_removal_time"] == pytest.approx(removal - 0.003)
    assert moved["derived"]["schedule"][0]["end"] == 0.007
    assert setup["derived"]["schedule"][0]["end"] == 0.01  # the input is not modified


# ------------------------------------------------------------------ the study key


def test_threshold_is_the_ratio_times_the_weight_times_the_diameter():
    study = load_study(TEMPLATE)
    job = J.select(J.expand(study), setup=[17], law=["linear"], simulator=["liggghts"],
                   seed=[1])[0]
    total = 0.0
    for line in J.particle_text(job).splitlines()[1:]:
        _, r, rho, *_ = line.split()
        r, rho = float(r), float(rho)
        total += rho * 4.0 / 3.0 * math.pi * r**3 * 9.81 * 2.0 * r
    sp = J.resolved_setup(job)["derived"]["settling"]
    assert sp["until"] == "rest" and REST_KINETIC_ENERGY_RATIO == 1e-4
    assert sp["kinetic_energy_threshold"] == pytest.approx(1e-4 * total, rel=1e-12)
    assert total == pytest.approx(1.881e-4, rel=1e-3)  # 556 MP particles (docs: settling)
    assert (sp["check_every"], sp["first_check"], sp["max_step"]) == (2500, 10000, 100000)
    # the schedule settles for max_time: simulated time and steps are upper bounds
    row = J.plan_row(job)
    assert row["simulated_time"] == pytest.approx(0.2 + 0.1)


def test_fixed_settling_keeps_the_old_job_ids(tmp_path):
    """A study with settling_time (no settling key) keeps the ids it had before the key."""
    path = tmp_path / "fixed.yaml"
    path.write_text(fixed_settling(TEMPLATE.read_text()))
    job = J.select(J.expand(load_study(path)), setup=[16], law=["sjkr2"],
                   simulator=["liggghts"], seed=[1])[0]
    assert job.job_id == "7c8d50a6bbc7d3e9"  # the pinned id before process.settling
    assert "settling" not in job.spec["process"]
    assert J.settling_plan(job).until == "time"


BAD = [
    ("    max_time: 0.2 ", "    max_time: 0.2025 ", "process.settling.max_time",
     "whole number of check intervals"),
    ("    check_interval: 0.005 ", "    check_interval: 0.0015 ",
     "process.settling.check_interval", "whole number of save intervals"),
    ("    min_time: 0.02 ", "    min_time: 0.3 ", "process.settling.min_time",
     "must not exceed max_time"),
    ("    until: rest ", "    until: never ", "process.settling.until", "allowed"),
    ("    kinetic_energy_ratio: 1.0e-4", "    kinetic_energy_ratio: 0.0",
     "process.settling.kinetic_energy_ratio", "must be > 0"),
    ("gravity: [0.0, 0.0, -9.81]", "gravity: [0.0, 0.0, 0.0]", "process.settling.until",
     "gravity is zero"),
    ("  settling:", FIXED_SETTLING + "  settling:", "process", "exactly one of"),
]


@pytest.mark.parametrize(("old", "new", "key", "words"), BAD, ids=[b[2] + b[3] for b in BAD])
def test_bad_settling_names_file_line_key(broken, old, new, key, words):
    path = broken(old, new, base=TEMPLATE)
    with pytest.raises(InputError) as info:
        load_study(path)
    assert_located(info.value, path, key, words)


def test_a_study_without_settling_is_refused(tmp_path):
    path = tmp_path / "none.yaml"
    path.write_text(fixed_settling(TEMPLATE.read_text()).replace(FIXED_SETTLING, ""))
    with pytest.raises(InputError, match="exactly one of settling_time") as info:
        load_study(path)
    assert info.value.key == "process"


# ------------------------------------------------------------------ shared creation


def test_shared_creation_settles_once_per_bed(tmp_path):
    """One settle per (PSD, seed, timestep, tolerance[, law]): both simulators share it;
    setups 16 and 17 (the same timestep and tolerance, only the punch speed differs)
    share it; the law is part of it only when it acts while settling."""
    study = load_study(PARITY)
    assert study.process.creation == "shared"
    all_jobs = J.expand(study)
    key = {j: settle_key(J.resolved_setup(j)) for j in all_jobs}
    by_bed: dict[tuple, set[str]] = {}
    for j, k in key.items():
        by_bed.setdefault((j.psd, j.seed, j.law), set()).add(k)
    assert all(len(v) == 1 for v in by_bed.values())  # every simulator, both setups
    assert len(set(key.values())) == len(study.psds) * len(study.seeds) * len(study.laws)
    assert {j.setup.id for j in all_jobs} == {16, 17}
    # without cohesion while settling the law is not part of the bed
    text = PARITY.read_text().replace("settling_cohesion: true", "settling_cohesion: false")
    path = tmp_path / "parity_nocoh.yaml"
    path.write_text(text)
    nocoh = load_study(path)
    keys = {settle_key(J.resolved_setup(j)) for j in J.expand(nocoh)}
    path = tmp_path / "parity_stricter.yaml"
    path.write_text(PARITY.read_text().replace("kinetic_energy_ratio: 1.0e-4",
                                               "kinetic_energy_ratio: 2.0e-4"))
    stricter = {settle_key(J.resolved_setup(j)) for j in J.expand(load_study(path))}
    assert len(keys) == len(nocoh.psds) * len(nocoh.seeds)
    assert not stricter & set(key.values())  # another criterion is another bed


# ------------------------------------------------------------------ real tiny runs

#: The tiny bed (24 spheres in an 8 mm die) pours until ~0.016 s (kinetic energy
#: peaks there) and calms to ~2e-2 x sum(m g d) by 0.03 s: a criterion of 3e-2 checked
#: every 1 ms from 0.02 s holds before 0.04 s; 1e-6 does not hold by 0.01 s.
REACHABLE = dict(ratio=0.03, min_time=0.02, max_time=0.04)
UNREACHABLE = dict(ratio=1e-6, min_time=0.004, max_time=0.01)


def rest_jobs(tmp: Path, simulator: str, *, ratio: float, min_time: float, max_time: float,
              creation: str = "per-simulator", laws: tuple[str, ...] = ("sjkr2",)) -> list[Path]:
    extra = [("  settling_time: 0.01 ",
              f"  settling: {{until: rest, kinetic_energy_ratio: {ratio}, check_interval: "
              f"0.001, min_time: {min_time}, max_time: {max_time}}} ")]
    if creation != "per-simulator":
        extra.append(("creation: per-simulator", f"creation: {creation}"))
    tmp.mkdir(parents=True, exist_ok=True)
    study = load_study(tiny_study(tmp, extra))
    sims = ["yade", "liggghts"] if simulator == "both" else [simulator]
    sel = J.select(J.expand(study), setup=[17], law=list(laws), simulator=sims, seed=[1])
    return [d for _, d, _ in J.prepare(sel, tmp / "jobs")]


def check_settling(d: Path, res: dict, *, at_rest: bool) -> dict:
    """What a run records about its settling, against its own timeseries."""
    assert res["status"] == "ok", res["failure_reason"]
    rec = json.loads((d / "raw" / "settling.json").read_text())
    setup = load_setup(d)
    sp = setup["derived"]["settling"]
    max_time = sp["max_step"] * setup["spec"]["timestep"]
    assert res["settling_until"] == "rest"
    assert res["settling_time_taken"] == rec["time"] and res["settling_steps"] == rec["step"]
    assert res["settling_at_rest"] is rec["at_rest"] is at_rest
    assert res["settling_kinetic_energy_threshold"] == sp["kinetic_energy_threshold"]
    thr = sp["kinetic_energy_threshold"]
    ts = pd.read_csv(d / "raw" / "timeseries.csv")
    ke = dict(zip(ts["time"].round(9), ts["kinetic_energy"], strict=True))
    t = round(rec["time"], 9)
    assert ke[t] == pytest.approx(rec["kinetic_energy"], rel=1e-9)  # the saved row's energy
    first = sp["first_check"] * setup["spec"]["timestep"]
    earlier = [ke[round(first + i * 0.001, 9)] for i in range(round((t - first) / 0.001))]
    assert all(e > thr for e in earlier)  # no earlier check was at rest
    if at_rest:
        assert rec["time"] < max_time - 1e-9 and rec["kinetic_energy"] <= thr
    else:
        assert rec["time"] == pytest.approx(max_time) and rec["kinetic_energy"] > thr
    return rec


def check_schedule_follows(d: Path, rec: dict) -> None:
    """The stages after settling start at the recorded time, in the job's timeseries."""
    setup = load_setup(d)
    ts = pd.read_csv(d / "timeseries.csv")
    t = rec["time"]
    assert ts[ts["stage"] == "settling"]["time"].max() == pytest.approx(t)
    comp = ts[ts["stage"] == "compaction"]
    assert comp["time"].min() == pytest.approx(t + setup["spec"]["process"]["save_interval"])
    gap0 = setup["spec"]["geometry"]["initial_gap"]
    at_t = ts[(ts["time"] - t).abs() < 1e-9].iloc[0]
    assert at_t["punch_gap"] == pytest.approx(gap0, abs=1e-9)
    v = setup["spec"]["punch_speed"]
    assert comp["punch_gap"].iloc[-1] == pytest.approx(gap0 - v * (comp["time"].iloc[-1] - t),
                                                      abs=1e-7)
    rest = ts[ts["stage"] == "rest"]
    moved = results.settled_setup(d, setup)["derived"]
    assert rest["time"].min() == pytest.approx(moved["matrix_removal_time"] + 0.0005)


@pytest.mark.liggghts
def test_liggghts_settles_until_rest_then_compacts(tmp_path):
    (d,) = rest_jobs(tmp_path, "liggghts", **REACHABLE)
    res = run_job(d)
    rec = check_settling(d, res, at_rest=True)
    check_schedule_follows(d, rec)
    setup = load_setup(d)
    after = setup["derived"]["n_steps"] - setup["derived"]["settling"]["max_step"]
    assert res["n_steps"] == rec["step"] + after
    assert "cohesion-study settled: step " + str(rec["step"]) in (d / "liggghts.log").read_text()


@pytest.mark.liggghts
def test_liggghts_stops_at_max_time_when_never_at_rest(tmp_path):
    (d,) = rest_jobs(tmp_path, "liggghts", **UNREACHABLE)
    res = run_job(d)
    rec = check_settling(d, res, at_rest=False)
    check_schedule_follows(d, rec)


@pytest.mark.yade
def test_yade_settles_until_rest_then_compacts(tmp_path):
    (d,) = rest_jobs(tmp_path, "yade", **REACHABLE)
    res = run_job(d, RunOptions(timeout=900))
    rec = check_settling(d, res, at_rest=True)
    check_schedule_follows(d, rec)
    run = json.loads((d / "raw" / "yade_run.json").read_text())
    assert run["settling"] == rec  # the script's own run record
    assert "at rest" in (d / "yade.log").read_text()


@pytest.mark.yade
def test_yade_stops_at_max_time_when_never_at_rest(tmp_path):
    (d,) = rest_jobs(tmp_path, "yade", **UNREACHABLE)
    res = run_job(d, RunOptions(timeout=900))
    rec = check_settling(d, res, at_rest=False)
    check_schedule_follows(d, rec)
    assert "NOT at rest (max_time reached)" in (d / "yade.log").read_text()


@pytest.mark.yade
@pytest.mark.liggghts
def test_shared_bed_settles_once_and_both_codes_start_at_its_time(tmp_path):
    dirs = rest_jobs(tmp_path, "both", creation="shared", **REACHABLE)
    assert len(dirs) == 2
    out = {load_setup(d)["spec"]["simulator"]: (d, run_job(d, RunOptions(timeout=900)))
           for d in dirs}
    settled = list((tmp_path / "jobs" / "_settled").iterdir())
    assert len(settled) == 1  # one bed for both codes
    status = json.loads((settled[0] / "settle-status.json").read_text())
    bed = json.loads((settled[0] / "raw" / "settling.json").read_text())
    assert status["settling"] == bed and bed["simulator"] == "liggghts" and bed["at_rest"]
    walls = []
    for sim, (d, res) in out.items():
        assert res["status"] == "ok", (sim, res["failure_reason"])
        rec = json.loads((d / "raw" / "settling.json").read_text())
        assert {k: rec[k] for k in bed} == bed  # the settle job's record, copied
        assert rec["source"] == str(settled[0] / "raw" / "settling.json")
        assert res["settling_time_taken"] == bed["time"] < 0.04
        ts = pd.read_csv(d / "timeseries.csv")
        assert ts["time"].iloc[0] == pytest.approx(bed["time"])  # compaction starts there
        check_schedule_follows_from_settled(d, bed)
        walls.append(res["settle_wall_time"])
    assert sorted(walls)[0] == 0.0 and sorted(walls)[1] > 0.0  # settled once, then reused


def check_settling_free(ts: pd.DataFrame) -> None:
    assert "settling" not in set(ts["stage"]) - {ts["stage"].iloc[0]}


def check_schedule_follows_from_settled(d: Path, bed: dict) -> None:
    setup = load_setup(d)
    ts = pd.read_csv(d / "timeseries.csv")
    check_settling_free(ts)
    comp = ts[ts["stage"] == "compaction"]
    assert comp["time"].min() == pytest.approx(bed["time"] + setup["spec"]["process"]
                                               ["save_interval"])
    moved = results.settled_setup(d, setup)["derived"]
    rest = ts[ts["stage"] == "rest"]
    assert rest["time"].min() == pytest.approx(moved["matrix_removal_time"] + 0.0005)


def test_converge_refines_the_settling_plan_to_the_finer_timestep(tmp_path):
    """dt/2 (``cohesion-study converge``): the same check times and threshold in twice the
    steps, exactly the settling plan a study with that timestep gives."""
    from comparison.diagnostics import converge as C

    (d,) = rest_jobs(tmp_path / "a", "liggghts", **REACHABLE)
    (tmp_path / "b").mkdir()
    fine_text = (tmp_path / "a" / "tiny.yaml").read_text().replace(
        "{id: 17, timestep: {MP: 2.0e-6}", "{id: 17, timestep: {MP: 1.0e-6}", 1)
    assert fine_text != (tmp_path / "a" / "tiny.yaml").read_text()
    (tmp_path / "b" / "fine.yaml").write_text(fine_text)
    fine = J.select(J.expand(load_study(tmp_path / "b" / "fine.yaml")), setup=[17],
                    law=["sjkr2"], simulator=["liggghts"], seed=[1])[0]
    refined = C.refined_setup(load_setup(d), 2)
    assert refined["derived"]["settling"] == J.resolved_setup(fine)["derived"]["settling"]
    assert refined["derived"]["settling"]["max_step"] == 2 * load_setup(d)["derived"][
        "settling"]["max_step"]


def test_escape_check_follows_the_recorded_settling(tmp_path):
    """Particles may leave once the matrix is removed: after the *recorded* settling, the
    removal comes earlier than setup.json's schedule says, and the check follows it."""
    from comparison.backends import check_escapes
    from comparison.config.errors import SimulationFailed

    setup = json.loads((ROOT / "tests" / "data" / "liggghts" / "setup.json").read_text())
    n0 = setup["derived"]["n_particles"]
    removal = setup["derived"]["matrix_removal_time"]  # 0.028 s when settling ends at 0.01 s
    (tmp_path / "raw").mkdir()
    times = [i * 0.0005 for i in range(77)]
    lost_at = removal - 0.002  # after the removal of a bed settled 3 ms earlier
    ts = pd.DataFrame({"time": times, "n_particles": [n0 - (t >= lost_at) for t in times]})
    ts.to_csv(tmp_path / "raw" / "timeseries.csv", index=False)
    with pytest.raises(SimulationFailed, match="escaped the die before matrix removal"):
        check_escapes(tmp_path, setup)  # by the planned schedule: before removal
    (tmp_path / "raw" / "settling.json").write_text(json.dumps({"time": 0.007, "step": 3500}))
    check_escapes(tmp_path, setup)  # settled at 0.007 s: the matrix was gone at 0.025 s


def test_until_time_settles_exactly_max_time(broken):
    text_path = broken("    until: rest ", "    until: time ", base=TEMPLATE)
    text_path.write_text(text_path.read_text().replace("    max_time: 0.2 ",
                                                       "    max_time: 0.01 "))
    study = load_study(text_path)  # min_time 0.02 > max_time is no error: nothing is checked
    job = J.select(J.expand(study), setup=[17], law=["linear"], simulator=["liggghts"],
                   seed=[1])[0]
    derived = J.resolved_setup(job)["derived"]
    assert derived["settling"] == {"until": "time", "check_every": 5000, "first_check": 5000,
                                   "max_step": 5000, "kinetic_energy_threshold": None}
    assert derived["schedule"][0]["end"] == 0.01
