"""The pure parts of a YADE compaction run, without YADE.

The plan of a run (:mod:`comparison.yade.plan`) against the job's step plan, the
readers of :mod:`comparison.yade.io` against its writer and the job's own
``particles.txt``, the domain box both backends use (:mod:`comparison.domain`), the
options (:mod:`comparison.yade.options`) and the failure reasons read from a log
(:mod:`comparison.yade.exits`).
"""

from __future__ import annotations

import json
import math
import typing
from pathlib import Path

import pytest
from tiny import tiny_study

from comparison import backends, formats, layout
from comparison import jobs as J
from comparison.config.study import load_study
from comparison.domain import BOX_MARGIN_DIAMETERS, domain_box
from comparison.inputs import stepplan
from comparison.liggghts import deck as lr
from comparison.liggghts import render as R
from comparison.yade import exits, frozen, options
from comparison.yade import io as yio
from comparison.yade.plan import plan, stage_at, start_record
from comparison.yade.scene import Scene


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[J.Job, dict]:
    """The first job of the tiny study and its setup.json."""
    study = load_study(tiny_study(tmp_path_factory.mktemp("study")))
    job = J.expand(study)[0]
    return job, J.resolved_setup(job)


# ------------------------------------------------------------------ plan


@pytest.mark.parametrize("mode", formats.MODES)
def test_plan_runs_the_step_plan(tiny, mode):
    _, setup = tiny
    sp = stepplan.step_plan_of(setup)
    settled = sp.settling.max_step if mode == "from_settled" else None
    p = plan(setup, mode, settled)
    bounds = sp.stage_steps(settled)
    assert [s["name"] for s in p["stages"]] == [s["name"] for s in setup["derived"]["schedule"]]
    assert {s["name"]: (s["first"], s["last"]) for s in p["stages"]} == bounds
    assert [s["punch_velocity"] for s in p["stages"]] == [
        s["punch_velocity"] for s in setup["derived"]["schedule"]
    ]
    assert (p["start"], p["end"]) == sp.span(mode, settled)
    assert p["saves"] == set(sp.save_steps(p["start"], p["end"]))
    assert p["snapshots"] == sp.run_snapshots(mode, settled)
    assert p["removal"] == bounds["rest"][0]
    assert p["dt"] == setup["spec"]["timestep"] and p["save_every"] == sp.save_every
    # every event once, in order, inside the run; every save and snapshot is an event
    assert p["events"] == sorted(set(p["events"]))
    assert p["events"][0] == p["start"] and p["events"][-1] == p["end"]
    assert p["saves"] | set(p["snapshots"].values()) <= set(p["events"])
    if mode == "settle":
        assert p["end"] == bounds["settling"][1]
    if mode == "full":
        assert p["start"] == 0 and p["end"] == sp.last_step()


def test_settling_until_rest_replans_from_the_settled_step(tiny):
    _, setup = tiny
    setup = json.loads(json.dumps(setup))
    n = setup["derived"]["settling"]["max_step"]
    setup["derived"]["settling"] = dict(until="rest", check_every=n // 10, first_check=n // 2,
                                        max_step=n, kinetic_energy_threshold=1e-9)
    setup = stepplan.with_step_plan(setup)
    sp = stepplan.step_plan_of(setup)
    assert len(sp.settling.check_steps()) > 1
    assert plan(setup, "full")["settle_loop"] and plan(setup, "settle")["settle_loop"]
    early = sp.settling.check_steps()[0]
    again = plan(setup, "full", early)
    assert not again["settle_loop"]
    shift = sp.settling.max_step - early
    planned = plan(setup, "full")
    for before, after in zip(planned["stages"][1:], again["stages"][1:], strict=True):
        assert after["first"] == before["first"] - shift
    assert not plan(setup, "from_settled", early)["settle_loop"]


def test_stage_at(tiny):
    _, setup = tiny
    stages = plan(setup, "full")["stages"]
    for s in stages:
        if s["first"] < s["last"]:
            assert stage_at(stages, s["first"]) is s
            assert stage_at(stages, s["last"] - 1) is s
    assert stage_at(stages, stages[-1]["last"] + 10) is stages[-1]


def test_plan_refuses_what_the_step_plan_refuses(tiny):
    _, setup = tiny
    with pytest.raises(exits.InputProblem, match="mode"):
        plan(setup, "sideways")
    edited = json.loads(json.dumps(setup))
    edited["spec"]["timestep"] *= 2
    with pytest.raises(exits.InputProblem):
        plan(edited, "full")


def test_start_record_reads_the_settling_file_beside_the_state(tiny, tmp_path):
    _, setup = tiny
    state = tmp_path / "raw" / "settled.csv"
    state.parent.mkdir()
    planned = start_record(setup, state)
    assert planned["source"] is None
    assert planned["step"] == stepplan.step_plan_of(setup).settling.max_step
    (state.parent / layout.SETTLING_FILE).write_text(json.dumps({**planned, "step": 7}))
    assert start_record(setup, state)["step"] == 7
    (state.parent / layout.SETTLING_FILE).write_text("[1, 2]")
    with pytest.raises(exits.InputProblem, match="not a settling record"):
        start_record(setup, state)


# ------------------------------------------------------------------ files


def test_read_particles_reads_the_jobs_particle_file(tiny, tmp_path):
    job, setup = tiny
    path = tmp_path / "particles.txt"
    text = J.particle_text(job)
    path.write_text(text)
    rows = yio.read_particles(path)
    assert len(rows) == setup["derived"]["n_particles"]
    first = text.splitlines()[1].split()
    assert rows[0]["id"] == int(first[0]) and rows[0]["material"] == first[3]
    assert rows[0]["radius"] == float(first[1]) and rows[0]["density"] == float(first[2])
    assert rows[0]["pos"] == [float(v) for v in first[4:7]]
    assert all(r["vel"] == [0.0] * 3 and r["angvel"] == [0.0] * 3 for r in rows)
    path.write_text(text + "99 0.001 2500.0 MCC 0.0 0.0\n")
    with pytest.raises(exits.InputProblem, match="expected 7 columns, got 6"):
        yio.read_particles(path)


def test_settled_state_round_trips_exactly(tmp_path):
    rows = [
        [3, 1e-3 / 3, 1500.0, "MCC", 0.1, -0.2, 1 / 7, 0.0, -1e-300, 2.5e-7, 3.0, -4.0, 0.1 + 0.2],
        [11, 0.00105, 1560.5, "lactose", -1e-3, 2e-3, 5e-3, 1e-9, 2e-9, 3e-9, 0.0, 0.0, -0.0],
    ]
    path = tmp_path / "raw" / "settled.csv"
    yio.write_csv(path, formats.SETTLED_COLUMNS, rows)
    assert path.read_text().splitlines()[0] == ",".join(formats.SETTLED_COLUMNS)
    back = yio.read_settled(path)
    for row, got in zip(rows, back, strict=True):
        assert [got["id"], got["radius"], got["density"], got["material"], *got["pos"],
                *got["vel"], *got["angvel"]] == row
    assert math.copysign(1.0, back[1]["angvel"][2]) == -1.0  # -0.0 stays -0.0
    assert not list(path.parent.glob(".*"))  # no temporary file left behind


def test_read_settled_refuses_a_missing_or_incomplete_state(tmp_path):
    with pytest.raises(exits.InputProblem, match="run mode settle first"):
        yio.read_settled(tmp_path / "settled.csv")
    path = tmp_path / "settled.csv"
    yio.write_csv(path, formats.SETTLED_COLUMNS[:-1], [])
    with pytest.raises(exits.InputProblem, match=r"missing columns \['wz'\]"):
        yio.read_settled(path)


def test_csv_text_writes_numbers_exactly():
    text = yio.csv_text(["a", "b", "c"], [[1, 0.1 + 0.2, "x"], [2, 1e-320, "y"]])
    assert text == "a,b,c\n1,0.30000000000000004,x\n2,1e-320,y\n"


# ------------------------------------------------------------------ domain box


SPEC = {
    "geometry": {"die_diameter": 0.008, "punch_diameter": 0.0078, "die_height": 0.012,
                 "initial_gap": 0.010},
    "factory": {"top": 0.011},
    "process": {"retraction_gap": 0.006},
}


def test_domain_box_is_die_and_particles_plus_four_diameters():
    r = 0.001
    margin = BOX_MARGIN_DIAMETERS * 2 * r
    assert margin == 0.008
    lo, hi = domain_box(SPEC, [[0.0, 0.0, 0.002], [0.001, -0.001, 0.005]], [r, r / 2])
    assert lo == (-0.004 - margin, -0.004 - margin, 0.0 - margin)
    assert hi == (0.004 + margin, 0.004 + margin, 0.012 + margin)
    # a particle beyond the die and above the factory top widens the box
    lo, hi = domain_box(SPEC, [[0.0045, 0.0, 0.0125]], [r])
    assert hi == ((0.0045 + r) + margin, 0.004 + margin, (0.0125 + r) + margin)
    assert lo == (-0.004 - margin, -0.004 - margin, -margin)


def test_the_liggghts_box_is_the_domain_box(tiny):
    _, setup = tiny
    atoms = [lr.Atom(1, 1, 0.001, 1500.0, (0.0, 0.0, 0.003)),
             lr.Atom(2, 1, 0.0012, 1500.0, (0.003, -0.002, 0.0105))]
    box = R._box(setup, atoms)
    assert (box.lo, box.hi) == domain_box(setup["spec"], [a.position for a in atoms],
                                          [a.radius for a in atoms])


# ------------------------------------------------------------------ options and modes


def test_modes_are_defined_once():
    assert formats.MODES == typing.get_args(formats.Mode) == ("full", "settle", "from_settled")
    assert backends.Mode is formats.Mode
    choices = {a.dest: a.choices for a in options.parser()._actions}
    assert tuple(choices["mode"]) == formats.MODES
    assert tuple(choices["surfaces"]) == options.SURFACES


def test_parse_options(tmp_path, monkeypatch):
    monkeypatch.delenv("YADE_BATCH", raising=False)
    opts = options.parse_options([str(tmp_path)])
    assert (opts.jobdir, opts.mode, opts.surfaces) == (tmp_path.resolve(), "full", "mesh")
    assert opts.initial_state is None and opts.verlet_radii == options.VERLET_RADII
    opts = options.parse_options([str(tmp_path), "--mode", "from_settled"])
    assert opts.initial_state == tmp_path.resolve() / "raw" / "settled.csv"
    opts = options.parse_options([str(tmp_path), "--mode", "from_settled", "--initial-state",
                                  "s.csv", "--surfaces", "stl", "--vtk"])
    assert opts.initial_state == Path("s.csv") and opts.surfaces == "stl" and opts.vtk


def test_bad_options_are_input_problems(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("YADE_BATCH", raising=False)
    with pytest.raises(exits.InputProblem, match="needs --mode from_settled"):
        options.parse_options([str(tmp_path), "--initial-state", "s.csv"])
    with pytest.raises(exits.InputProblem, match="no job directory"):
        options.parse_options([""])
    for bad in (["--mode", "sideways"], ["--surfaces", "plane"], ["--verlet-radii", "x"]):
        with pytest.raises(SystemExit) as err:
            options.parse_options([str(tmp_path), *bad])
        assert err.value.code == 2
    assert "invalid choice: 'sideways'" in capsys.readouterr().err


def test_frozen_options(tmp_path):
    base = [str(tmp_path), "--state", "s.csv", "--out", str(tmp_path / "o")]
    assert frozen.parse([*base, "--gap", "0.004"]).steps == 1
    with pytest.raises(exits.InputProblem, match="--steps must be >= 1"):
        frozen.parse([*base, "--gap", "0.004", "--steps", "0"])
    for gap in ("0", "-1e-3", "nan", "inf"):
        with pytest.raises(exits.InputProblem, match="--gap must be a positive length"):
            frozen.parse([*base, f"--gap={gap}"])


def test_a_scene_needs_a_prepared_job(tmp_path, monkeypatch):
    monkeypatch.delenv("YADE_BATCH", raising=False)
    with pytest.raises(exits.InputProblem, match="not a prepared job"):
        Scene(options.parse_options([str(tmp_path)]))


def test_a_scene_plans_from_the_settled_step(tiny, tmp_path, monkeypatch):
    """Without YADE: the scene's plan starts where the initial state's settling ended."""
    monkeypatch.delenv("YADE_BATCH", raising=False)
    _, setup = tiny
    (tmp_path / "setup.json").write_text(json.dumps(setup))
    settled = tmp_path / "bed" / "settled.csv"
    settled.parent.mkdir()
    record = start_record(setup, settled)
    step = stepplan.step_plan_of(setup).settling.first_check
    (settled.parent / layout.SETTLING_FILE).write_text(json.dumps({**record, "step": step}))
    scene = Scene(options.parse_options([str(tmp_path), "--mode", "from_settled",
                                         "--initial-state", str(settled)]))
    assert scene.plan == plan(setup, "from_settled", step)
    assert scene.plan["start"] == step and (tmp_path / "raw").is_dir()
    assert scene.model.law == setup["spec"]["law"]


# ------------------------------------------------------------------ exits


def test_failure_reason_from_the_log(tmp_path):
    log = tmp_path / "yade.log"
    assert exits.failure_reason(log, 1) == "yade exited with status 1: no error message in the log"
    log.write_text("[compaction] t = 0 s\n[compaction] ERROR (input): cannot read x.stl: bad\n")
    assert exits.failure_reason(log, formats.EXIT_INPUT) == "bad input: cannot read x.stl: bad"
    log.write_text("[frozen] ERROR (NaN): non-finite position\n")
    reason = exits.failure_reason(log, formats.EXIT_NAN)
    assert reason == "non-finite state (NaN): non-finite position"
    log.write_text("Traceback (most recent call last):\n  File 'x', line 1\n"
                   "ValueError: first\nduring handling\nRuntimeError: deliberately broken\n")
    reason = exits.failure_reason(log, 1)
    assert reason == "yade exited with status 1: RuntimeError: deliberately broken"
    assert len({0, 1, formats.EXIT_INPUT, formats.EXIT_NAN}) == 4


def test_full_step_energies_take_back_half_a_kick():
    import numpy as np

    from comparison.yade.scene import full_step_energies

    dt, g = 1e-3, (0.0, 0.0, -9.81)
    mass, inertia = np.array([2.0]), np.array([0.5])
    # free fall from rest at step n: YADE holds v(n + 1/2) = dt/2 g, no force
    trans, rot = full_step_energies(mass, inertia, np.array([[0.0, 0.0, -0.5 * dt * 9.81]]),
                                    np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), g, dt)
    assert trans == pytest.approx(0.0, abs=1e-30) and rot == 0.0
    # a mode flipping sign every step: w(n - 1/2) = -3, w(n + 1/2) = +3 after T(n) = 6 I/dt;
    # the full-step spin is their mean, 0, where YADE's own energy reads 1/2 I 3^2
    torque = np.array([[0.0, 6.0 * 0.5 / dt, 0.0]])
    trans, rot = full_step_energies(mass, inertia, np.zeros((1, 3)), np.array([[0.0, 3.0, 0.0]]),
                                    np.array([[0.0, 0.0, 2.0 * 9.81]]), torque, g, dt)
    assert rot == pytest.approx(0.0, abs=1e-24) and trans == pytest.approx(0.0, abs=1e-30)
    # a steady spin and velocity are what they are
    trans, rot = full_step_energies(mass, inertia, np.array([[1.0, 0.0, 0.0]]),
                                    np.array([[0.0, 0.0, 4.0]]), np.array([[0.0, 0.0, 19.62]]),
                                    np.zeros((1, 3)), g, dt)
    assert trans == pytest.approx(1.0) and rot == pytest.approx(0.5 * 0.5 * 16.0)
