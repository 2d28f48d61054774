"""The YADE compaction backend and yade-batch tables, run for real on a tiny die.

The tiny study is ``configs/demo.yaml`` with 40 particles in a 10 mm die and a
short schedule (settling 0.02 s, compaction 10 -> 4 mm at 0.5 m/s, retraction to
5.5 mm, 0.01 s rest): ~22 500 steps per job, a few seconds each.

Golden files: ``tests/golden/batch_table*.txt``; regenerate after an intended
change with ``COHESION_STUDY_REGEN_GOLDEN=1 .venv/bin/pytest tests/test_backend_yade.py
-k golden`` and review the diff.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import TEMPLATE, fixed_settling, retimed

from comparison import formats, jobs
from comparison.backends import RunOptions, run_job
from comparison.campaigns import batch
from comparison.config.errors import InputError
from comparison.config.study import load_study
from comparison.measure import results
from comparison.yade_backend import compaction as yade_backend

GOLDEN = Path(__file__).resolve().parent / "golden"
REGEN = os.environ.get("COHESION_STUDY_REGEN_GOLDEN") == "1"
LAWS = ("none", "sjkr", "sjkr2", "linear")

TINY = [
    ("count: 556", "count: 40"),
    ("die_diameter: 0.022", "die_diameter: 0.010"),
    ("punch_diameter: 0.022", "punch_diameter: 0.010"),
    ("initial_gap: 0.025", "initial_gap: 0.010"),
    ("die_height: 0.030", "die_height: 0.012"),
    ("diameter: 0.020 ", "diameter: 0.0094 "),
    ("top: 0.025", "top: 0.0098"),
    ("settling_time: 0.1 ", "settling_time: {settling} "),
    ("compaction_gap: 0.008", "compaction_gap: 0.004"),
    ("retraction_gap: 0.016", "retraction_gap: 0.0055"),
    ("rest_time: 0.05", "rest_time: 0.01"),
    ("save_interval: 0.001", "save_interval: 0.0005"),
    ("contact_times: [0.01, 0.05]", "contact_times: [0.002, 0.01]"),
    ("tolerance: 1.0e-5, punch_speed: 0.1}", "tolerance: 1.0e-4, punch_speed: 0.5}"),
    ("laws: [sjkr, sjkr2, linear]", "laws: [none, sjkr, sjkr2, linear]"),
    ("seeds: [1, 2]", "seeds: [1]"),
]


def tiny_study(path: Path, settling: float = 0.02, extra: tuple = ()) -> Path:
    """Write the tiny study to ``path`` (a .yaml file)."""
    text = fixed_settling(TEMPLATE.read_text())
    for old, new in [*TINY, *extra]:
        assert text.count(old) >= 1, f"{old!r} not in demo.yaml"
        text = text.replace(old, new.replace("{settling}", repr(settling)), 1)
    path.write_text(text)
    return path


def prepare_tiny(
    out: Path, settling: float = 0.02, laws: tuple[str, ...] = LAWS, extra: tuple = ()
) -> dict[str, Path]:
    """Prepared tiny YADE jobs (setup 16), one per law: {law: jobdir}."""
    study = load_study(tiny_study(out.parent / f"{out.name}.yaml", settling, extra))
    sel = jobs.select(jobs.expand(study), setup=[16], simulator=["yade"], law=laws)
    return {job.law: d for job, d, _ in jobs.prepare(sel, out)}


def timeseries(jobdir: Path) -> pd.DataFrame:
    return pd.read_csv(jobdir / results.RAW_DIR / results.RAW_TIMESERIES)


def setup_of(jobdir: Path) -> dict:
    return json.loads((jobdir / "setup.json").read_text())


def stage_rows(ts: pd.DataFrame, setup: dict, name: str) -> pd.DataFrame:
    s = next(st for st in setup["derived"]["schedule"] if st["name"] == name)
    return ts[(ts["time"] > s["start"] + 1e-9) & (ts["time"] <= s["end"] + 1e-9)]


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    """Every law run once through run_job (law none with VTK output)."""
    dirs = prepare_tiny(tmp_path_factory.mktemp("tiny") / "jobs")
    out = {}
    for law, d in dirs.items():
        out[law] = (d, run_job(d, RunOptions(timeout=600, vtk=law == "none")))
    return out


# ------------------------------------------------------------------ every law


@pytest.mark.yade
@pytest.mark.parametrize("law", LAWS)
def test_law_runs_and_measures(ran, law):
    d, res = ran[law]
    assert res["status"] == "ok", res["failure_reason"]
    assert set(results.RESULT_KEYS) <= set(res)
    assert res["simulator"] == "yade" and res["law"] == law
    assert res["simulator_version"] == "2023.02a"
    setup = setup_of(d)
    assert res["n_steps"] == setup["derived"]["n_steps"]
    assert res["wall_time"] > 0 and res["steps_per_second"] > 0
    assert (d / "yade.log").is_file()
    assert res["porosity_final"] < res["porosity_initial"]
    assert 0.0 < res["porosity_final"] < 1.0
    if law != "none":
        assert res["contacts_t1"] > 0 and res["contacts_t2"] > 0


@pytest.mark.yade
@pytest.mark.parametrize("law", LAWS)
def test_punch_force_sign_and_peak(ran, law):
    d, res = ran[law]
    setup = setup_of(d)
    ts = timeseries(d)
    comp = stage_rows(ts, setup, "compaction")
    # the particles push the upper punch up (positive) and the lower punch down; unclipped
    # (clip_normal_force false, as LIGGGHTS) a separating contact's damping may pull a
    # little at its end: at most a hundred-thousandth of the peak here
    peak_force = comp["punch_force"].max()
    assert peak_force > 1.0
    assert comp["punch_force"].min() >= -1e-5 * peak_force
    assert comp["lower_punch_force"].min() >= -1e-5 * peak_force
    t_max = next(s for s in setup["derived"]["schedule"] if s["name"] == "compaction")["end"]
    assert res["max_punch_force_time"] == pytest.approx(t_max, abs=1.5e-3)
    peak = comp.loc[comp["punch_force"].idxmax()]
    # both punches carry the bed; the wall friction takes the difference
    assert 0.5 * peak["punch_force"] < peak["lower_punch_force"] <= 1.05 * peak["punch_force"]
    # the punch face follows the schedule: initial gap -> compaction gap -> retraction gap
    spec = setup["spec"]
    assert ts["punch_z"].iloc[0] == pytest.approx(spec["geometry"]["initial_gap"], abs=1e-12)
    assert comp["punch_z"].iloc[-1] == pytest.approx(spec["process"]["compaction_gap"], abs=1e-9)
    assert ts["punch_z"].iloc[-1] == pytest.approx(spec["process"]["retraction_gap"], abs=1e-9)


@pytest.mark.yade
def test_raw_output_schema_and_save_grid(ran):
    d, _ = ran["sjkr2"]
    setup = setup_of(d)
    ts = timeseries(d)
    assert list(ts.columns) == results.TIMESERIES_COLUMNS
    save = setup["spec"]["process"]["save_interval"]
    k = ts["time"].to_numpy() / save
    np.testing.assert_allclose(k, np.arange(len(ts)), atol=1e-9)
    assert ts["time"].iloc[0] == 0.0
    assert ts["time"].iloc[-1] == pytest.approx(setup["derived"]["simulated_time"])
    assert (ts["n_particles"] <= setup["derived"]["n_particles"]).all()
    # the parts sum to the total (each at the full step, as LIGGGHTS reports them)
    parts = ts["kinetic_energy_translational"] + ts["kinetic_energy_rotational"]
    np.testing.assert_allclose(parts, ts["kinetic_energy"], rtol=1e-9, atol=0.0)
    assert (ts["kinetic_energy_rotational"] > 0).any()
    assert (ts["kinetic_energy_translational"] > ts["kinetic_energy_rotational"]).any()
    for name in results.SNAPSHOTS:
        snap = pd.read_csv(results.snapshot_path(d, name))
        assert list(snap.columns) == results.SNAPSHOT_COLUMNS
        assert len(snap) > 0 and np.isfinite(snap.to_numpy(float)).all()
    # snapshots are taken at exactly the steps of their instants
    run = json.loads((d / "raw" / "yade_run.json").read_text())
    dt = setup["spec"]["timestep"]
    sched = {s["name"]: s for s in setup["derived"]["schedule"]}
    t1, t2 = setup["spec"]["process"]["contact_times"]
    rest = sched["rest"]["start"]
    want = {
        "compaction_start": sched["compaction"]["start"],
        "max_compaction": sched["compaction"]["end"],
        "removal_t1": rest + t1,
        "removal_t2": rest + t2,
        "final": sched["rest"]["end"],
    }
    assert run["snapshot_steps"] == {k: round(v / dt) for k, v in want.items()}
    # the timeseries' contacts and bed top at each snapshot instant are the snapshot's
    for name, t in want.items():
        snap = results.read_snapshot(results.snapshot_path(d, name))
        row = ts.iloc[int((ts["time"] - t).abs().idxmin())]
        assert row["n_contacts"] == results.count_contacts(snap), name
        assert row["bed_top"] == pytest.approx(results.bed_top(snap), rel=1e-12), name
    assert ts["n_contacts"].max() > 0
    # no facet-facet pairs are kept by the collider
    assert all("facet-facet" not in c for c in run["interaction_counts"].values())


@pytest.mark.yade
def test_settling_weight_rests_on_the_lower_punch(ran):
    d, _ = ran["none"]
    setup = setup_of(d)
    ts = timeseries(d)
    settle = stage_rows(ts, setup, "settling")
    assert (settle["punch_force"] == 0.0).all()  # the bed never reaches the upper punch
    # unclipped (as LIGGGHTS) a particle bouncing off the punch pulls on it briefly at the
    # end of its impact; the bed's weight dominates
    low = settle["lower_punch_force"]
    assert low.max() > 0.0
    assert low.min() >= -0.5 * low.max()
    assert low.iloc[-5:].mean() > 0.0


@pytest.mark.yade
def test_vtk_output(ran):
    d, _ = ran["none"]
    files = sorted((d / "vtk").glob("*.vtk"))
    n_saves = len(timeseries(d))
    assert len([f for f in files if "spheres" in f.name]) == n_saves
    assert len([f for f in files if "facets" in f.name]) == n_saves
    assert not (ran["linear"][0] / "vtk").exists()


@pytest.mark.yade
def test_matrix_removal_and_escapes(ran):
    """After the matrix goes, a cohesionless bed may spill; particles out of the box count."""
    for law in LAWS:
        d, res = ran[law]
        ts = timeseries(d)
        run = json.loads((d / "raw" / "yade_run.json").read_text())
        gone = len(run["particles_out_of_box"])
        assert ts["n_particles"].iloc[-1] == setup_of(d)["derived"]["n_particles"] - gone
        assert res["particles_lost"] >= gone
    # cohesion holds the compact together; without it the bed falls apart
    assert ran["sjkr2"][1]["contacts_t2"] > 10 * max(ran["none"][1]["contacts_t2"], 1)
    # after the matrix removal the punches are their STL facets, which the bed touches
    d = ran["sjkr2"][0]
    run = json.loads((d / "raw" / "yade_run.json").read_text())
    assert run["surfaces"] == "mesh"
    assert "sphere-lower_punch" in run["interaction_counts"]["final"]
    # the released compact rattles between the punches (it is as tall as the gap the upper
    # punch retracted to): whether the last step or a given output row catches it on the
    # lower punch is chaotic (4 rows with the per-contact callback, 2-3 with the compiled
    # pass, whose tensile contacts keep LIGGGHTS's shear cap)
    rest = stage_rows(timeseries(d), setup_of(d), "rest")
    assert (rest["lower_punch_force"].iloc[2:] > 0).sum() >= 1


@pytest.mark.yade
def test_stl_surfaces_run(spare_job):
    """The STL facets as contact surfaces throughout (``--surfaces stl``)."""
    from comparison import simulators

    (spare_job / "raw").mkdir()
    out = simulators.run_yade(
        yade_backend.SCRIPT,
        [str(spare_job), "--surfaces", "stl"],
        spare_job,
        log=spare_job / "yade.log",
        timeout=600,
    )
    assert out.returncode == 0, (spare_job / "yade.log").read_text()[-2000:]
    run = json.loads((spare_job / "raw" / "yade_run.json").read_text())
    assert run["surfaces"] == "stl"
    counts = run["interaction_counts"]["max_compaction"]
    assert counts["sphere-upper_punch"]["real"] > 0


# ------------------------------------------------------------------ settle -> from_settled


@pytest.mark.yade
def test_settle_then_from_settled(tmp_path):
    d = prepare_tiny(tmp_path / "jobs", settling=0.05, laws=("none",))["none"]
    setup = setup_of(d)
    (d / "raw").mkdir()
    info = yade_backend.run(d, setup, RunOptions(mode="settle", timeout=600))
    settle_steps = round(0.05 / setup["spec"]["timestep"])
    assert info["n_steps"] == settle_steps
    state = pd.read_csv(d / "raw" / "settled.csv")
    assert list(state.columns) == formats.SETTLED_COLUMNS
    assert len(state) == setup["derived"]["n_particles"]
    ts = timeseries(d)
    assert ts["time"].iloc[-1] == pytest.approx(0.05)
    # sign check: at rest the lower punch carries the bed's weight (less wall friction)
    weight = float((state["density"] * 4 / 3 * math.pi * state["radius"] ** 3).sum()) * 9.81
    tail = ts[ts["time"] >= 0.045]["lower_punch_force"]
    assert 0.7 * weight < tail.mean() < 1.1 * weight
    saved = tmp_path / "settled.csv"
    shutil.copy(d / "raw" / "settled.csv", saved)

    res = run_job(d, RunOptions(mode="from_settled", initial_state=saved, timeout=600))
    assert res["status"] == "ok", res["failure_reason"]
    ts2 = timeseries(d)
    assert ts2["time"].iloc[0] == pytest.approx(0.05)  # the full schedule's clock
    save = setup["spec"]["process"]["save_interval"]
    np.testing.assert_allclose(ts2["time"] / save, np.round(ts2["time"] / save), atol=1e-9)
    assert res["n_steps"] == setup["derived"]["n_steps"] - settle_steps
    start = pd.read_csv(results.snapshot_path(d, "compaction_start"))
    np.testing.assert_allclose(  # moved by the vanishing-dt step only
        start[["x", "y", "z"]].to_numpy(), state[["x", "y", "z"]].to_numpy(), rtol=0, atol=1e-12
    )
    assert ts2["punch_z"].iloc[0] == pytest.approx(setup["spec"]["geometry"]["initial_gap"])
    # the first row holds the settled bed's forces (a zero-dt step), as the full run's row
    assert ts2["lower_punch_force"].iloc[0] == pytest.approx(
        ts["lower_punch_force"].iloc[-1], rel=0.3
    )


@pytest.mark.yade
def test_run_job_settles_without_cohesion_first(tmp_path):
    """settling_cohesion false: run_job settles in JOBDIR/settle (law none), then compacts."""
    extra = (("settling_cohesion: true", "settling_cohesion: false"),)
    d = prepare_tiny(tmp_path / "jobs", laws=("sjkr2",), extra=extra)["sjkr2"]
    res = run_job(d, RunOptions(timeout=600))
    assert res["status"] == "ok", res["failure_reason"]
    assert res["mode"] == "from_settled" and res["settled_by"] == "yade"
    settle_setup = setup_of(d / "settle")
    assert settle_setup["spec"]["law"] == "none"
    run = json.loads((d / "settle" / "raw" / "yade_run.json").read_text())
    assert run["contact_model"]["law"] == "none" and run["mode"] == "settle"
    ts = timeseries(d)
    assert ts["time"].iloc[0] == pytest.approx(setup_of(d)["spec"]["process"]["settling_time"])
    assert res["max_punch_force"] > 1.0


@pytest.mark.yade
@pytest.mark.liggghts
def test_run_job_from_a_bed_settled_by_liggghts(tmp_path):
    """creation shared: LIGGGHTS settles the bed, YADE compacts it (settled.csv both ways)."""
    extra = (("creation: per-simulator", "creation: shared"),)
    d = prepare_tiny(tmp_path / "jobs", laws=("linear",), extra=extra)["linear"]
    res = run_job(d, RunOptions(timeout=600))
    assert res["status"] == "ok", res["failure_reason"]
    assert res["settled_by"] == "liggghts" and res["mode"] == "from_settled"
    settled = pd.read_csv(Path(res["settle_dir"]) / "raw" / "settled.csv")
    start = pd.read_csv(results.snapshot_path(d, "compaction_start"))
    assert len(start) == len(settled)
    np.testing.assert_allclose(
        start[["x", "y", "z"]].to_numpy(), settled[["x", "y", "z"]].to_numpy(), atol=1e-12
    )
    assert res["max_punch_force"] > 1.0


# ------------------------------------------------------------------ failures


@pytest.fixture
def spare_job(tmp_path):
    return prepare_tiny(tmp_path / "jobs", laws=("none",))["none"]


def _retime(d: Path, dt: float) -> None:
    """The job in ``d`` at timestep ``dt`` (settling and step plan re-derived)."""
    (d / "setup.json").write_text(json.dumps(retimed(setup_of(d), dt)))


@pytest.mark.yade
def test_nan_fails_with_reason(spare_job):
    lines = (spare_job / "particles.txt").read_text().splitlines()
    f = lines[3].split()
    f[2] = "nan"  # density
    lines[3] = " ".join(f)
    (spare_job / "particles.txt").write_text("\n".join(lines) + "\n")
    res = run_job(spare_job, RunOptions(timeout=600))
    assert res["status"] == "failed"
    assert res["failure_reason"].startswith("non-finite state (NaN)")
    assert res["log"] == "yade.log" and (spare_job / "yade.log").is_file()
    assert json.loads((spare_job / "results.json").read_text())["status"] == "failed"


@pytest.mark.yade
def test_huge_timestep_fails_with_reason(spare_job):
    _retime(spare_job, 2.5e-4)  # 12x the Rayleigh time
    res = run_job(spare_job, RunOptions(timeout=600))
    assert res["status"] == "failed"
    assert "escaped" in res["failure_reason"] or "NaN" in res["failure_reason"]
    assert (spare_job / "yade.log").is_file()


@pytest.mark.yade
def test_corrupted_stl_fails_with_reason(spare_job):
    (spare_job / "upper_punch.stl").write_text("solid upper_punch\n  facet normal 0 0 -1\n ???\n")
    res = run_job(spare_job, RunOptions(timeout=600))
    assert res["status"] == "failed"
    assert res["failure_reason"].startswith("bad input")
    assert "upper_punch.stl" in res["failure_reason"]
    assert res["log"] == "yade.log"


@pytest.mark.yade
def test_timeout_fails_with_reason(spare_job):
    res = run_job(spare_job, RunOptions(timeout=0.5))
    assert res["status"] == "failed" and "timeout" in res["failure_reason"]


# ------------------------------------------------------------------ yade-batch


def _fake_jobs(root: Path, sim: str = "yade") -> list[Path]:
    out = []
    for name in ("job_a", "job_b"):
        d = root / name
        d.mkdir(parents=True)
        (d / "setup.json").write_text(json.dumps({"job_id": name, "spec": {"simulator": sim}}))
        out.append(d)
    return out


@pytest.mark.parametrize("variant", ["", "_from_settled"])
def test_batch_table_golden(tmp_path, variant):
    dirs = _fake_jobs(tmp_path / "root")
    if variant:
        path = batch.write_batch_table(
            dirs,
            tmp_path / "out",
            mode="from_settled",
            threads=2,
            vtk=True,
            initial_states=[None, tmp_path / "s.csv"],
        )
    else:
        path = batch.write_batch_table(dirs, tmp_path / "out")
    assert path == (tmp_path / "out" / batch.TABLE_FILE).resolve()
    text = path.read_text().replace(str(tmp_path.resolve()), "{TMP}")
    golden = GOLDEN / f"batch_table{variant}.txt"
    if REGEN:
        golden.write_text(text)
    assert text == golden.read_text()


def test_batch_table_rejects(tmp_path):
    with pytest.raises(InputError, match="not a yade job"):
        batch.write_batch_table(_fake_jobs(tmp_path / "l", "liggghts"), tmp_path)
    spaced = _fake_jobs(tmp_path / "with space")
    with pytest.raises(InputError, match="whitespace"):
        batch.write_batch_table(spaced, tmp_path)
    with pytest.raises(InputError, match=r"no setup\.json"):
        batch.write_batch_table([tmp_path], tmp_path)
    with pytest.raises(InputError, match="mode"):
        batch.write_batch_table(_fake_jobs(tmp_path / "m"), tmp_path, mode="fast")


@pytest.mark.yade
def test_yade_batch_runs_a_table(tmp_path):
    """A real yade-batch run of two tiny jobs (and a broken one) leaves the backend's output."""
    dirs = prepare_tiny(tmp_path / "jobs", laws=("none", "linear", "sjkr"))
    (dirs["sjkr"] / "matrix.stl").write_text("solid matrix\nendsolid matrix\n")
    table = batch.write_batch_table(dirs.values(), tmp_path)
    rc = batch.run_batch(table, jobs=2, timeout=600)
    log = table.with_suffix(".log").read_text()
    assert rc == 0, log
    assert "http://localhost:9" in log  # the status page ran (bound to 127.0.0.1)
    for law in ("none", "linear"):
        d = dirs[law]
        assert (d / "yade.log").is_file(), log
        jl = (d / "yade.log").read_text()
        assert "closed servers: ThreadingTCPServer" in jl
        for f in yade_backend.expected_outputs("full"):
            assert (d / f).is_file(), (law, f, jl[-2000:])
        ts = timeseries(d)
        assert list(ts.columns) == results.TIMESERIES_COLUMNS
        assert len(ts) == len(ts["time"].unique())
        res = batch.batch_results(d)
        assert res["status"] == "ok", res["failure_reason"]
        assert set(results.RESULT_KEYS) <= set(res) and res["max_punch_force"] > 1.0
        assert json.loads((d / "results.json").read_text())["status"] == "ok"
    bad = batch.batch_results(dirs["sjkr"])
    assert bad["status"] == "failed"
    assert bad["failure_reason"].startswith("bad input") and "matrix.stl" in bad["failure_reason"]
    # the same job through run_job gives the same numbers, bit for bit
    from comparison.diagnostics.reproduce import INPUTS, compare

    again = tmp_path / "again" / dirs["linear"].name
    again.mkdir(parents=True)
    for name in INPUTS:
        shutil.copyfile(dirs["linear"] / name, again / name)
    res = run_job(again)
    stored = json.loads((dirs["linear"] / "results.json").read_text())
    assert compare(stored, res, pd.read_csv(dirs["linear"] / "timeseries.csv"),
                   pd.read_csv(again / "timeseries.csv"), bitwise=True) == []
