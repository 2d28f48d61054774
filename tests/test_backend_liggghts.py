"""The LIGGGHTS die-compaction backend: golden decks, parsers, and real small runs.

Golden files: ``tests/golden/compaction_<law>.in`` (mode full, every law) and
``tests/golden/compaction_sjkr2_<variant>.in`` (the other modes, VTK output, settling
without cohesion) are the decks rendered from the stored setup
``tests/data/liggghts/setup.json``. After an intended change of the deck, regenerate
them and review the diff::

    COHESION_STUDY_REGEN_GOLDEN=1 .venv/bin/pytest tests/test_backend_liggghts.py -k golden

Parser data: ``tests/data/liggghts/`` holds real output of that setup's job (32
spheres, sjkr2): the thermo file and screen log of a ``from_settled`` run, its
``max_compaction`` snapshot dump and the settled-state dump of a ``settle`` run
(see its README).

Real runs: a tiny study built from ``configs/demo.yaml`` (32 spheres in an 8 mm die,
19 000 steps, well under a second per run).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import TEMPLATE, fixed_settling

from comparison import jobs as J
from comparison import laws
from comparison.backends import SETTLED_FILE, RunOptions, load_setup, run_job
from comparison.cli import main as cli
from comparison.config.errors import InputError, ReadError
from comparison.config.study import load_study
from comparison.formats import SETTLED_COLUMNS
from comparison.inputs.schedule import settling_plan
from comparison.inputs.stepplan import with_step_plan
from comparison.liggghts import compaction as C
from comparison.liggghts import deck as lr
from comparison.liggghts import io as LIO
from comparison.liggghts import plan as P
from comparison.liggghts import render as R
from comparison.liggghts.io import parse_dump
from comparison.measure import results

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden"
DATA = HERE / "data" / "liggghts"
REGEN = os.environ.get("COHESION_STUDY_REGEN_GOLDEN") == "1"

#: configs/demo.yaml -> a tiny die: (pattern, replacement); each must match.
TINY = [
    (r"(die_diameter:\s*)[0-9.e-]+", r"\g<1>0.008"),
    (r"(punch_diameter:\s*)[0-9.e-]+", r"\g<1>0.008"),
    (r"(die_height:\s*)[0-9.e-]+", r"\g<1>0.015"),
    (r"(initial_gap:\s*)[0-9.e-]+", r"\g<1>0.012"),
    (r"(\n  diameter:\s*)[0-9.e-]+", r"\g<1>0.0075"),  # factory
    (r"(\n  top:\s*)[0-9.e-]+", r"\g<1>0.012"),  # factory
    (r"(settling_time:\s*)[0-9.e-]+", r"\g<1>0.01"),
    (r"(compaction_gap:\s*)[0-9.e-]+", r"\g<1>0.005"),
    (r"(retraction_gap:\s*)[0-9.e-]+", r"\g<1>0.007"),
    (r"(rest_time:\s*)[0-9.e-]+", r"\g<1>0.01"),
    (r"(save_interval:\s*)[0-9.e-]+", r"\g<1>0.0005"),
    (r"(contact_times:\s*)\[[^\]]*\]", r"\g<1>[0.002, 0.01]"),
    (r"(count:\s*)556", r"\g<1>32"),
    (r"(tolerance:\s*)1\.0e-5", r"\g<1>1.0e-4"),
    (r"\nlaws:.*", "\nlaws: [none, sjkr, sjkr2, sjkr2_paper, linear]"),
    (r"\nsimulators:.*", "\nsimulators: [liggghts]"),
    (r"\nseeds:.*", "\nseeds: [1]"),
]


def tiny_study_text() -> str:
    text = fixed_settling(TEMPLATE.read_text())
    for pattern, replacement in TINY:
        text, n = re.subn(pattern, replacement, text)
        assert n >= 1, f"{pattern!r} not in {TEMPLATE.name}"
    return text


@pytest.fixture(scope="module")
def prepared(tmp_path_factory) -> dict[str, Path]:
    """The tiny study's setup-17 jobs, one per law, prepared once: {law: job dir}."""
    root = tmp_path_factory.mktemp("tiny")
    path = root / "tiny.yaml"
    path.write_text(tiny_study_text())
    assert cli(["validate", str(path)]) == 0
    jobs = J.select(J.expand(load_study(path)), setup=[17])
    assert sorted(j.law for j in jobs) == sorted(laws.LAW_NAMES)
    return {job.law: d for job, d, _ in J.prepare(jobs, root / "jobs")}


@pytest.fixture
def job(prepared, tmp_path):
    """``job(law)``: a fresh copy of a prepared job directory."""
    count = iter(range(1000))

    def make(law: str) -> Path:
        dst = tmp_path / f"{law}_{next(count)}"
        shutil.copytree(prepared[law], dst)
        return dst

    return make


def render(setup: dict, mode: str, atoms: list, *, settled_step: int | None = None,
           vtk: bool = False) -> dict[str, str]:
    """The deck files of ``setup`` in ``mode``: its plan, then :func:`R.render`."""
    return R.render(setup, P.plan(setup, mode, settled_step), atoms, vtk=vtk)


def stored_setup(law: str = "sjkr2", **process: object) -> dict:
    """The stored setup with another law (its default cap) or process values."""
    setup = json.loads((DATA / "setup.json").read_text())
    setup["spec"]["law"] = law
    setup["spec"]["friction_cap"] = laws.resolve_cap(law, None)
    setup["spec"]["process"].update(process)
    return setup


def stored_atoms(setup: dict, *, moving: bool = False) -> list:
    """Atoms of the stored settled dump (with velocities and spins if ``moving``)."""
    frame = LIO.settled_frame(parse_dump(DATA / "settled.dump"), setup)
    types = {name: i + 1 for i, name in enumerate(setup["spec"]["mixture"])}
    return [
        lr.Atom(
            int(r.id),
            types[r.material],
            float(r.radius),
            float(r.density),
            (float(r.x), float(r.y), float(r.z)),
            *(
                ((float(r.vx), float(r.vy), float(r.vz)), (float(r.wx), float(r.wy), float(r.wz)))
                if moving
                else ()
            ),
        )
        for r in frame.itertuples(index=False)
    ]


def stage_end(setup: dict, name: str) -> float:
    return next(s["end"] for s in setup["derived"]["schedule"] if s["name"] == name)


# ------------------------------------------------------------------ golden decks


GOLDEN_CASES = [
    *((f"compaction_{law}.in", law, "full", False, {}) for law in laws.LAW_NAMES),
    ("compaction_sjkr2_settle.in", "sjkr2", "settle", False, {}),
    ("compaction_sjkr2_from_settled.in", "sjkr2", "from_settled", False, {}),
    ("compaction_sjkr2_vtk.in", "sjkr2", "full", True, {}),
    (
        "compaction_sjkr2_settle_without_cohesion.in",
        "sjkr2",
        "settle",
        False,
        {"settling_cohesion": False},
    ),
]


@pytest.mark.parametrize(
    ("fname", "law", "mode", "vtk", "process"), GOLDEN_CASES, ids=[c[0] for c in GOLDEN_CASES]
)
def test_rendered_decks_match_golden(fname, law, mode, vtk, process):
    setup = stored_setup(law, **process)
    files = render(setup, mode, stored_atoms(setup), vtk=vtk)
    assert set(files) == {R.DECK, R.DATA_FILE}
    deck = files[R.DECK]
    if REGEN:
        (GOLDEN / fname).write_text(deck)
    assert deck == (GOLDEN / fname).read_text(), f"{fname} differs from golden (see module doc)"


#: The stored setup settling until rest: checks every 500 steps from step 2000, at most
#: to step 5000 (its fixed settling's 0.01 s), threshold 1e-8 J.
UNTIL_REST = {"until": "rest", "check_every": 500, "first_check": 2000, "max_step": 5000,
              "kinetic_energy_threshold": 1e-8}
REST_GOLDEN = [
    ("compaction_sjkr2_until_rest.in", "full", None),
    ("compaction_sjkr2_settle_until_rest.in", "settle", None),
    ("compaction_sjkr2_from_settled_at_3500.in", "from_settled", 3500),
]


def rest_setup() -> dict:
    setup = stored_setup("sjkr2")
    process = setup["spec"]["process"]
    process.pop("settling_time")
    process["settling"] = {"until": "rest", "kinetic_energy_ratio": 1e-4,
                           "check_interval": 0.001, "min_time": 0.004, "max_time": 0.01}
    setup["derived"]["settling"] = dict(UNTIL_REST)
    return setup


@pytest.mark.parametrize(("fname", "mode", "settled"), REST_GOLDEN,
                         ids=[c[0] for c in REST_GOLDEN])
def test_until_rest_decks_match_golden(fname, mode, settled):
    setup = rest_setup()
    deck = render(setup, mode, stored_atoms(setup), settled_step=settled)[R.DECK]
    if REGEN:
        (GOLDEN / fname).write_text(deck)
    assert deck == (GOLDEN / fname).read_text(), f"{fname} differs from golden (see module doc)"


def test_until_rest_deck_loops_on_the_kinetic_energy():
    """The settling loop: a first run to the first check, then check-interval runs; the
    criterion is c_ke + c_erot against the threshold written exactly; compaction's run
    lengths are those of the fixed deck (relative to the settled step)."""
    deck = render(rest_setup(), "full", stored_atoms(rest_setup()))[R.DECK]
    fixed = render(stored_setup(), "full", stored_atoms(stored_setup()))[R.DECK]
    lines = deck.splitlines()
    runs = [ln.split()[1] for ln in lines if ln.startswith("run ")]
    fixed_runs = [ln.split()[1] for ln in fixed.splitlines() if ln.startswith("run ")]
    assert runs[:2] == ["2000", "500"]  # to the first check, then one check interval
    assert runs[2:] == fixed_runs[1:]  # compaction, retraction, rest: unchanged lengths
    assert "variable        settle_rest equal (c_ke+c_erot)<=1e-08" in lines
    assert 'if              "${settle_step} >= 5000" then "jump SELF settle_done"' in lines
    assert lines.index("label           settle_check") < lines.index(
        "jump            SELF settle_check") < lines.index("label           settle_done")
    # from_settled at step 3500: the fixed deck's stages, 1500 steps earlier
    fs = P.plan(rest_setup(), "from_settled", 3500)
    assert fs.first_step == 3500 and fs.snapshots["max_compaction"] == 3500 + 7000
    assert not fs.settle_loop


def test_deck_structure_follows_the_law_mapping():
    for law in laws.LAW_NAMES:
        setup = stored_setup(law)
        deck = render(setup, "full", stored_atoms(setup))[R.DECK]
        m = laws.liggghts_cohesion(law, setup["spec"]["friction_cap"], 3.0e6)
        pair = next(line for line in deck.splitlines() if line.startswith("pair_style"))
        assert pair.split()[1:6] == ["gran", "model", "hertz", "tangential", "history"]
        assert ("cohesion " + str(m.model)) in pair if m.model else "cohesion" not in pair
        assert ("tangential_reduce on" in pair) == (m.model is not None and m.tangential_reduce)
        walls = [line for line in deck.splitlines() if "wall/gran" in line]
        assert len(walls) == 2 and all("cohesion" not in w for w in walls)
        assert "n_meshes 3 meshes matrix lower_punch upper_punch" in walls[0]
        assert "n_meshes 2 meshes lower_punch upper_punch" in walls[1]
        coh = [
            line
            for line in deck.splitlines()
            if line.startswith("fix") and "cohesionEnergyDensity" in line
        ]
        if m.model is None:
            assert coh == []
        else:  # 3 types (2 materials + wall): k between particles, 0 with the wall
            values = [float(v) for v in coh[0].split()[-9:]]
            k = m.energy_density
            assert values == [k, k, 0.0, k, k, 0.0, 0.0, 0.0, 0.0]
    # sjkr2_paper writes half of k into sjkr2
    deck = render(stored_setup("sjkr2_paper"), "full", stored_atoms(stored_setup()))[R.DECK]
    assert "peratomtypepair 3 1500000.0 1500000.0 0.0" in deck


def test_wall_cohesion_switches_on_the_wall_entries():
    setup = stored_setup("sjkr")
    setup["spec"]["interactions"]["wall_cohesion"] = True
    deck = render(setup, "full", stored_atoms(setup))[R.DECK]
    walls = [line for line in deck.splitlines() if "wall/gran" in line]
    assert all("cohesion sjkr" in w and w.endswith("tangential_reduce on") for w in walls)
    assert "cohesionEnergyDensity peratomtypepair 3 " + " ".join(["3000000.0"] * 9) in deck


def test_plan_follows_the_schedule():
    setup = stored_setup()
    pl = P.plan(setup, "full")
    assert pl.dt == 2e-6 and pl.every == 250
    assert pl.stages == {
        "settling": (0, 5000),
        "compaction": (5000, 12000),
        "retraction": (12000, 14000),
        "rest": (14000, 19000),
    }
    assert pl.snapshots == {
        "compaction_start": 5000,
        "max_compaction": 12000,
        "removal_t1": 15000,
        "removal_t2": 19000,
        "final": 19000,
    }
    assert (pl.first_step, pl.last_step, pl.n_steps) == (0, 19000, 19000)
    assert P.plan(setup, "settle").snapshots == {"compaction_start": 5000}
    fs = P.plan(setup, "from_settled")
    assert (fs.first_step, fs.start_step, fs.n_steps, fs.grid[0]) == (5000, 4999, 14000, 5000)


def test_data_file_writes_diameters_and_spins():
    setup = stored_setup()
    frame = LIO.settled_frame(parse_dump(DATA / "settled.dump"), setup)
    data = render(setup, "from_settled", stored_atoms(setup, moving=True))[R.DATA_FILE]
    lines = data.splitlines()
    assert "32 atoms" in lines and "3 atom types" in lines
    first = lines[lines.index("Atoms") + 2].split()
    assert float(first[2]) == 2.0 * frame["radius"][0]  # diameter, not radius
    assert float(first[3]) == frame["density"][0]
    vel = lines[lines.index("Velocities") + 2].split()
    assert [float(v) for v in vel[1:]] == list(frame.loc[0, ["vx", "vy", "vz", "wx", "wy", "wz"]])


# ------------------------------------------------------------------ parsers


def test_parse_thermo_file():
    blocks = LIO.parse_thermo(DATA / "from_settled_thermo.txt")
    assert len(blocks) == 5  # zero-length step, compaction, retraction, rest (2 runs)
    for b in blocks:
        assert list(b.columns) == list(LIO.THERMO_COLUMNS.values())
        assert b["step"].dtype == np.int64 and b["atoms"].dtype == np.int64
    assert list(blocks[0]["step"]) == [4999, 5000]
    first = blocks[1].iloc[0]
    assert first["step"] == 5000 and first["atoms"] == 32
    assert first["upper_punch_z"] == 0.012
    last = blocks[-1].iloc[-1]
    assert last["step"] == 19000
    assert last["upper_punch_z"] == pytest.approx(0.007, abs=1e-14)
    assert last["ke_translational"] == 2.4054957275859134e-05


def test_parse_thermo_screen_log_gives_the_same_blocks():
    from_log = LIO.parse_thermo(DATA / "from_settled_screen.log")
    from_file = LIO.parse_thermo(DATA / "from_settled_thermo.txt")
    assert len(from_log) == len(from_file)
    for a, b in zip(from_log, from_file, strict=True):
        pd.testing.assert_frame_equal(a, b)


def test_loop_times_give_each_runs_wall_time_and_its_steps():
    text = (DATA / "from_settled_screen.log").read_text()
    loops = LIO.loop_times(text)
    blocks = LIO.parse_thermo(DATA / "from_settled_thermo.txt")
    assert [n for _, n in loops] == [int(b["step"].iloc[-1] - b["step"].iloc[0]) for b in blocks]
    assert loops[1] == (0.265925, 7000)
    assert LIO.loop_times("Loop time of 1 on 1 procs\n") == []


def test_parse_thermo_refuses_files_without_a_block(tmp_path):
    (tmp_path / "empty.txt").write_text("LIGGGHTS (Version ...)\nERROR: nothing\n")
    with pytest.raises(ReadError):
        LIO.parse_thermo(tmp_path / "empty.txt")
    with pytest.raises(ReadError):
        LIO.parse_thermo(tmp_path / "missing.txt")


def test_timeseries_keeps_the_first_row_of_each_step():
    setup = stored_setup()
    pl = P.plan(setup, "from_settled")
    blocks = LIO.parse_thermo(DATA / "from_settled_thermo.txt")
    ts = LIO.timeseries_frame(blocks, pl)
    assert list(ts.columns) == results.TIMESERIES_COLUMNS
    assert len(ts) == (19000 - 5000) // 250 + 1
    assert np.allclose(ts["time"], 0.01 + 0.0005 * np.arange(len(ts)), rtol=0, atol=1e-15)
    row = ts[ts["time"].round(12) == 0.024].iloc[0]  # max compaction: the run's last row
    assert row["punch_force"] == 147.14635211849784  # not the next run's doubled setup row
    assert row["punch_z"] == pytest.approx(0.005, abs=1e-14)
    assert row["lower_punch_force"] == 92.69007364716019  # positive: pushed down
    first = ts.iloc[0]  # from the zero-length step, not the compaction run's setup row
    assert first["lower_punch_force"] == 0.00030303652106356709
    assert first["kinetic_energy"] == pytest.approx(1.3142674076243777e-06, rel=1e-15)
    assert first["kinetic_energy_translational"] == 1.1687054460181907e-06  # c_ke
    assert first["kinetic_energy_rotational"] == 1.4556196160618716e-07  # c_erot
    assert ts["n_particles"].tolist() == [32] * len(ts)
    # contacts (half of contact/atom's sum) and bed top at max compaction are the snapshot's
    snap = LIO.snapshot_frame(parse_dump(DATA / "snapshot_max_compaction.dump"))
    assert row["n_contacts"] == results.count_contacts(snap) > 0
    assert row["bed_top"] == pytest.approx(results.bed_top(snap), rel=1e-12)
    assert ts["n_contacts"].dtype == np.int64
    short = [b[b["step"] < 15000] for b in blocks]
    with pytest.raises(ReadError, match="stops before step 15000"):
        LIO.timeseries_frame(short, pl)


def test_snapshot_and_settled_frames():
    snap = LIO.snapshot_frame(parse_dump(DATA / "snapshot_max_compaction.dump"))
    assert list(snap.columns) == results.SNAPSHOT_COLUMNS
    assert len(snap) == 32 and snap["id"].tolist() == list(range(1, 33))
    assert (snap["radius"] == 0.00105).all()
    settled = LIO.settled_frame(parse_dump(DATA / "settled.dump"), stored_setup())
    assert list(settled.columns) == SETTLED_COLUMNS
    assert set(settled["material"]) == {"material1", "material2"}
    assert sorted(settled["density"].unique()) == [3000.0, 3500.0]


# ------------------------------------------------------------------ real runs


def _check_full_run(jobdir: Path, res: dict) -> pd.DataFrame:
    setup = load_setup(jobdir)
    spec = setup["spec"]
    assert res["status"] == "ok", res["failure_reason"]
    assert set(results.RESULT_KEYS) <= set(res)
    assert res["simulator_version"] == "3.8.0" and res["threads"] == 1
    assert res["n_steps"] == 19000 and res["wall_time"] > 0
    assert res["log"] == "liggghts.log" and (jobdir / "liggghts.log").exists()
    assert (
        res["liggghts_mapping"]["cohesion"]
        == laws.liggghts_cohesion(spec["law"], spec["friction_cap"], 3e6).model
    )
    ts = pd.read_csv(jobdir / "raw" / "timeseries.csv")
    assert list(ts.columns) == results.TIMESERIES_COLUMNS
    save = spec["process"]["save_interval"]
    assert np.allclose(ts["time"], save * np.arange(len(ts)), rtol=0, atol=1e-15)
    assert ts["time"].iloc[-1] == pytest.approx(setup["derived"]["simulated_time"])
    for name in results.SNAPSHOTS:
        snap = results.read_snapshot(results.snapshot_path(jobdir, name))
        assert list(snap.columns) == results.SNAPSHOT_COLUMNS
    _check_contact_columns(jobdir, setup, ts)
    return ts


def _check_contact_columns(jobdir: Path, setup: dict, ts: pd.DataFrame) -> None:
    """The timeseries' contacts and bed top at each snapshot instant are the snapshot's."""
    sched = {s["name"]: s for s in setup["derived"]["schedule"]}
    t1, t2 = setup["spec"]["process"]["contact_times"]
    rest = sched["rest"]["start"]
    instants = {"compaction_start": sched["compaction"]["start"],
                "max_compaction": sched["compaction"]["end"], "removal_t1": rest + t1,
                "removal_t2": rest + t2, "final": sched["rest"]["end"]}
    counted = 0
    for name, t in instants.items():
        snap = results.read_snapshot(results.snapshot_path(jobdir, name))
        row = ts.iloc[int((ts["time"] - t).abs().idxmin())]
        assert row["time"] == pytest.approx(t, abs=1e-12)
        assert row["n_contacts"] == results.count_contacts(snap), name
        assert row["bed_top"] == pytest.approx(results.bed_top(snap), rel=1e-12), name
        counted += row["n_contacts"]
    assert counted > 0


@pytest.mark.liggghts
@pytest.mark.parametrize("law", laws.LAW_NAMES)
def test_each_law_compacts_the_tiny_die(job, law):
    jobdir = job(law)
    res = run_job(jobdir)
    ts = _check_full_run(jobdir, res)
    setup = load_setup(jobdir)
    t0, t1 = stage_end(setup, "settling"), stage_end(setup, "compaction")
    save = setup["spec"]["process"]["save_interval"]
    # the upper punch face moves as scheduled
    at = {round(t, 9): row for t, row in zip(ts["time"], ts.itertuples(), strict=True)}
    assert at[0.0].punch_z == 0.012
    assert at[round(t1, 9)].punch_z == pytest.approx(0.005, abs=1e-12)
    assert ts["punch_z"].iloc[-1] == pytest.approx(0.007, abs=1e-12)
    # the bed pushes the upper punch up and the lower punch down: both positive
    peak = at[round(t1, 9)]
    assert peak.punch_force > 0 and peak.lower_punch_force > 0
    assert res["max_punch_force"] > 10.0
    assert abs(res["max_punch_force_time"] - t1) <= 2 * save + 1e-12
    assert peak.punch_force >= 0.8 * res["max_punch_force"]
    assert (ts.loc[ts["time"] < t0 - 1e-12, "punch_force"] == 0).all()  # not touched yet
    assert res["porosity_final"] < res["porosity_initial"]
    assert res["contacts_t1"] > 0
    assert (ts.loc[ts["time"] < t1, "n_particles"] == 32).all()


@pytest.mark.liggghts
def test_settle_then_from_settled_gives_the_same_schema(job, tmp_path):
    settle_dir = job("sjkr2")
    setup = load_setup(settle_dir)
    (settle_dir / "raw").mkdir()
    info = C.run(settle_dir, setup, RunOptions(mode="settle"))
    assert info["n_steps"] == 5000 and info["mode"] == "settle"
    settled = pd.read_csv(settle_dir / "raw" / SETTLED_FILE)
    assert list(settled.columns) == SETTLED_COLUMNS and len(settled) == 32
    particles = pd.read_csv(
        settle_dir / "particles.txt",
        sep=" ",
        comment="#",
        names=["id", "radius", "density", "material", "x", "y", "z"],
    )
    pd.testing.assert_frame_equal(
        settled[["id", "radius", "density", "material"]],
        particles[["id", "radius", "density", "material"]],
    )
    ts_settle = pd.read_csv(settle_dir / "raw" / "timeseries.csv")
    assert ts_settle["time"].iloc[-1] == pytest.approx(0.01)
    state = tmp_path / "shared_settled.csv"  # run_job clears raw/: keep the state elsewhere
    shutil.copy(settle_dir / "raw" / SETTLED_FILE, state)

    jobdir = job("sjkr2")
    res = run_job(jobdir, RunOptions(mode="from_settled", initial_state=state))
    assert res["status"] == "ok", res["failure_reason"]
    assert res["n_steps"] == 14000 and res["mode"] == "from_settled"
    ts = pd.read_csv(jobdir / "raw" / "timeseries.csv")
    assert list(ts.columns) == results.TIMESERIES_COLUMNS
    assert ts["time"].iloc[0] == pytest.approx(0.01, abs=1e-15)
    assert np.allclose(ts["time"], 0.01 + 0.0005 * np.arange(len(ts)), rtol=0, atol=1e-15)
    # the run starts from the settled state exactly: positions, velocities, spins
    start = results.read_snapshot(results.snapshot_path(jobdir, "compaction_start"))
    for c in ("x", "y", "z", "vx", "vy", "vz"):
        assert np.array_equal(start[c].to_numpy(), settled[c].to_numpy())
    mass = settled["density"] * 4.0 / 3.0 * math.pi * settled["radius"] ** 3
    v2 = settled["vx"] ** 2 + settled["vy"] ** 2 + settled["vz"] ** 2
    w2 = settled["wx"] ** 2 + settled["wy"] ** 2 + settled["wz"] ** 2
    ke = float((0.5 * mass * v2 + 0.2 * mass * settled["radius"] ** 2 * w2).sum())
    assert ts["kinetic_energy"].iloc[0] == pytest.approx(ke, rel=1e-12)
    assert ts["kinetic_energy"].iloc[0] == pytest.approx(
        ts_settle["kinetic_energy"].iloc[-1], rel=1e-12
    )
    # the lower punch carries the settled bed from the first row on (zero-length step)
    assert ts["lower_punch_force"].iloc[0] > 0


@pytest.mark.liggghts
def test_settling_without_cohesion_runs_settle_then_from_settled(job):
    jobdir = job("sjkr2")
    path = jobdir / "setup.json"
    setup = json.loads(path.read_text())
    setup["spec"]["process"]["settling_cohesion"] = False
    path.write_text(json.dumps(setup))
    with pytest.raises(InputError, match="settling_cohesion"):
        render(setup, "full", stored_atoms(setup))
    res = run_job(jobdir)  # settles in jobdir/settle with law none, then compacts
    assert res["status"] == "ok", res["failure_reason"]
    assert res["n_steps"] == 14000
    deck = (jobdir / R.DECK).read_text()
    assert "mode from_settled" in deck and "cohesion sjkr2" in deck
    settle_deck = (jobdir / "settle" / R.DECK).read_text()
    assert "mode settle" in settle_deck and "cohesion" not in settle_deck.split("pair_style")[1]
    ts = pd.read_csv(jobdir / "raw" / "timeseries.csv")
    assert ts["time"].iloc[0] == pytest.approx(0.01, abs=1e-15)


@pytest.mark.liggghts
def test_vtk_output(job):
    jobdir = job("sjkr2")
    res = run_job(jobdir, RunOptions(vtk=True))
    assert res["status"] == "ok", res["failure_reason"]
    files = {p.name for p in (jobdir / "vtk").iterdir()}
    for kind, last in (("particles", 19000), ("punches", 19000), ("matrix", 14000)):
        steps = sorted(
            int(m.group(1)) for f in files if (m := re.fullmatch(rf"{kind}_(\d+)\.vtk", f))
        )
        assert steps == list(range(0, last + 1, 250)), kind
    text = (jobdir / "vtk" / "particles_19000.vtk").read_text()
    assert "radius" in text


@pytest.mark.liggghts
def test_corrupted_stl_fails_with_the_reason_and_keeps_the_log(job):
    jobdir = job("sjkr2")
    (jobdir / "matrix.stl").write_text("solid broken\n  facet normal 0 0 1\n    outer loop\n")
    res = run_job(jobdir)
    assert res["status"] == "failed"
    assert res["failure_reason"].startswith("LIGGGHTS reported: ERROR")
    assert res["log"] == "liggghts.log" and (jobdir / "liggghts.log").exists()
    assert json.loads((jobdir / results.RESULTS_FILE).read_text())["status"] == "failed"


@pytest.mark.liggghts
def test_exploding_timestep_fails_and_does_not_raise(job):
    jobdir = job("none")
    path = jobdir / "setup.json"
    setup = json.loads(path.read_text())
    dt = setup["spec"]["timestep"] = 2.5e-4  # ~12 Rayleigh times: the bed blows apart
    assert setup["derived"]["settling"]["until"] == "time"
    settling_time = setup["derived"]["schedule"][0]["end"]
    setup["derived"]["settling"] = settling_plan(dt=dt, settling_time=settling_time).as_dict()
    path.write_text(json.dumps(with_step_plan(setup)))
    res = run_job(jobdir)
    assert res["status"] == "failed"
    assert res["failure_reason"]
    assert (jobdir / "liggghts.log").exists()


def test_missing_initial_state_is_an_input_error(job):
    jobdir = job("sjkr2")
    with pytest.raises(InputError, match="initial_state"):
        C.run(jobdir, load_setup(jobdir), RunOptions(mode="from_settled"))


def test_settled_step_is_checked_against_the_criterion(tmp_path):
    """The harness re-evaluates the criterion on the thermo rows: the settled step the
    deck printed must be the first check at rest (else the output is unusable)."""
    setup = rest_setup()
    pl = P.plan(setup, "full")
    steps = list(range(0, 5001, 250))
    # kinetic energy (trans + rot) above 1e-8 J until step 3000, below from 3500 on
    ke = {s: (2e-8 if s <= 3000 else 5e-9) for s in steps}
    block = pd.DataFrame({"step": steps, "atoms": 32, "upper_punch_fz": 0.0,
                          "lower_punch_fz": 0.0, "upper_punch_z": 0.012,
                          "ke_translational": [0.6 * ke[s] for s in steps],
                          "ke_rotational": [0.4 * ke[s] for s in steps],
                          "rayleigh_fraction": 0.1, "skin_fraction": 0.1})
    log = tmp_path / "liggghts.log"
    log.write_text(f"{LIO.SETTLED_MARKER} step 3500 kinetic_energy 5e-09 at_rest 1\n")
    new, rec = C._settled([block], pl, setup, log)
    assert (rec["step"], rec["at_rest"], rec["time"]) == (3500, True, 0.007)
    assert rec["kinetic_energy"] == pytest.approx(5e-9)
    assert new.stages["compaction"] == (3500, 10500) and new.last_step == 17500
    log.write_text(f"{LIO.SETTLED_MARKER} step 4000 kinetic_energy 5e-09 at_rest 1\n")
    with pytest.raises(ReadError, match="criterion holds first at step 3500"):
        C._settled([block], pl, setup, log)
    log.write_text("no marker\n")
    with pytest.raises(ReadError, match="settling loop did not end"):
        C._settled([block], pl, setup, log)
