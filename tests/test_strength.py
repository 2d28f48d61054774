"""The diametral (Brazilian) test without a simulator: the study key, its plan and stop
rule, the deck it renders, and its metrics on hand-built particle sets with known answers.

The real runs of the stage in both codes are in ``tests/test_strength_runs.py``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import assert_located
from tiny import tiny_study

from comparison.config.errors import InputError
from comparison.config.study import load_study
from comparison.inputs.stepplan import step_plan
from comparison.inputs.strength import StrengthPlan, platen_force, strength_end
from comparison.jobs import expand
from comparison.jobs.prepared import render_job, resolved_setup
from comparison.liggghts import plan as P
from comparison.liggghts import render as R
from comparison.liggghts.deck import Atom
from comparison.measure.results import strength as M

GOLDEN = Path(__file__).parent / "golden"
REGEN = os.environ.get("REGEN_GOLDEN") == "1"

#: The tiny study's test: platens at 0.05 m/s each, the default stop.
STRENGTH_LINE = ("  contact_times: [0.002, 0.01]",
                 "  contact_times: [0.002, 0.01]\n  strength: {platen_speed: 0.05}")


def tiny_with(tmp_path: Path, strength: str = "{platen_speed: 0.05}") -> Path:
    return tiny_study(tmp_path, [("  contact_times: [0.002, 0.01]",
                                  f"  contact_times: [0.002, 0.01]\n  strength: {strength}")])


def job_of(path: Path, simulator: str = "liggghts", law: str = "sjkr2"):
    return next(j for j in expand(load_study(path)) if j.simulator == simulator
                and j.law == law and j.seed == 1 and j.setup.id == 17)


# ------------------------------------------------------------------ the study key


BAD = [
    ("{platen_speed: 0}", "process.strength.platen_speed", "> 0"),
    ("{platen_material: steel}", "process.strength.platen_material", "unknown material"),
    ("{platen_material: material1}", "process.strength.platen_material", "particle material"),
    ("{force_fraction: 1.0}", "process.strength.force_fraction", "(0, 1)"),
    ("{min_strain: 0.3, max_strain: 0.2}", "process.strength.min_strain", "below max_strain"),
    ("{start_time: 0.001}", "process.strength.start_time", "second contact count"),
    ("{clearance: 0.01}", "process.strength.clearance", "two particle diameters"),
    ("{platen_sped: 0.05}", "process.strength.platen_sped", "unknown key"),
]


@pytest.mark.parametrize(("value", "key", "words"), BAD, ids=[b[1] + b[0] for b in BAD])
def test_bad_strength_values_name_file_line_key(tmp_path, value, key, words):
    path = tiny_with(tmp_path, value)
    with pytest.raises(InputError) as info:
        load_study(path)
    assert_located(info.value, path, key, words)


def test_without_the_key_nothing_changes(tmp_path):
    """No test: no strength stage, no platen files, the job ids of before."""
    plain = job_of(tiny_study(tmp_path))
    assert "strength" not in plain.spec["process"]
    assert [s.name for s in plain.schedule.stages][-1] == "rest"
    files = render_job(plain)
    assert "platen_a.stl" not in files
    assert "strength" not in json.loads(files["setup.json"])["derived"]


def test_the_stage_and_its_plan(tmp_path):
    job = job_of(tiny_with(tmp_path, "{platen_speed: 0.05, start_time: 0.015}"))
    setup = resolved_setup(job)
    names = [s["name"] for s in setup["derived"]["schedule"]]
    assert names == ["settling", "compaction", "retraction", "rest", "strength"]
    sched = {s["name"]: s for s in setup["derived"]["schedule"]}
    assert sched["rest"]["end"] - sched["rest"]["start"] == pytest.approx(0.015)
    test = StrengthPlan.from_dict(setup["derived"]["strength"])
    # 8 mm die, 0.2 mm clearance: platens at -/+4.2 mm; each travels at most
    # 0.2 mm + 0.2 x 4 mm = 1 mm at 0.05 m/s = 0.02 s = 10 000 steps of 2 us
    assert test.platen_x() == pytest.approx((-0.0042, 0.0042))
    assert test.max_steps == 10_000
    assert test.first_check == round((0.0002 + 0.01 * 0.004) / 0.05 / 2e-6)
    assert test.platen_material == "wall"
    sp = step_plan(setup)
    bounds = sp.stage_steps()
    assert bounds["strength"][1] - bounds["strength"][0] == 10_000
    assert sp.last_step() == bounds["strength"][1]
    checks = sp.strength_checks()
    assert checks[0] >= bounds["strength"][0] + test.first_check
    assert all(c % sp.save_every == 0 for c in checks)
    assert checks[-1] <= bounds["strength"][1]
    files = render_job(job)
    assert {"platen_a.stl", "platen_b.stl"} <= set(files)
    assert files["platen_a.stl"].count("facet normal 1 0 0") == 2
    assert files["platen_b.stl"].count("facet normal -1 0 0") == 2


def _plan(**kw) -> StrengthPlan:
    base = dict(platen_speed=0.01, platen_material="wall", die_diameter=0.02, clearance=1e-4,
                platen_height=0.01, platen_half_width=0.012, force_fraction=0.5,
                min_strain=0.0, max_strain=0.1, first_check=10, max_steps=100)
    base.update(kw)
    return StrengthPlan(**base)


def test_stop_rule_force_drop_and_strain():
    plan = _plan()
    # checks at the multiples of 10 from 1000 + 10 to 1000 + 100
    assert plan.check_steps(1000, 10) == list(range(1010, 1101, 10))
    assert plan.check_steps(1005, 10) == list(range(1020, 1101, 10))
    rising = {s: 1.0 + (s - 1000) for s in range(1010, 1101, 10)}
    assert strength_end(plan, 1000, 10, rising) == (1100, "strain", rising[1100])
    force = {1010: 0.0, 1020: 2.0, 1030: 8.0, 1040: 5.0, 1050: 4.0, 1060: 9.0}
    # 4.0 <= 0.5 x 8.0 at step 1050 (the later 9.0 never counts)
    assert strength_end(plan, 1000, 10, force) == (1050, "force_drop", 8.0)
    # no peak yet: a zero force does not end the test
    assert strength_end(plan, 1000, 10, {**dict.fromkeys(range(1010, 1101, 10), 0.0)})[1] == (
        "strain")
    assert platen_force(-3.0, 5.0) == 4.0


# ------------------------------------------------------------------ the deck


def _tiny_deck(tmp_path: Path) -> str:
    job = job_of(tiny_with(tmp_path))
    setup = json.loads(render_job(job)["setup.json"])
    from comparison.yade.io import read_particles

    d = tmp_path / "job"
    d.mkdir()
    (d / "particles.txt").write_text(render_job(job)["particles.txt"])
    types = {name: i + 1 for i, name in enumerate(setup["spec"]["mixture"])}
    atoms = [Atom(p["id"], types[p["material"]], p["radius"], p["density"], tuple(p["pos"]))
             for p in read_particles(d / "particles.txt")]
    return R.render(setup, P.plan(setup, "full"), atoms)[R.DECK]


def test_strength_deck_matches_golden(tmp_path):
    deck = _tiny_deck(tmp_path)
    fname = "compaction_sjkr2_strength.in"
    if REGEN:
        (GOLDEN / fname).write_text(deck)
    assert deck == (GOLDEN / fname).read_text(), f"{fname} differs from golden"


def test_strength_deck_structure(tmp_path):
    deck = _tiny_deck(tmp_path)
    assert "meshes matrix lower_punch upper_punch platen_a platen_b" in deck
    assert "meshes lower_punch upper_punch platen_a platen_b" in deck  # after removal
    assert "fix             move_platen_a all move/mesh mesh platen_a linear 0.05 0.0 0.0" in deck
    assert "move/mesh mesh platen_b linear -0.05 0.0 0.0" in deck
    assert deck.rstrip().endswith('peak ${strength_peak}"')  # the loop is the deck's end
    final = deck.index("write_dump      all custom liggghts_snapshot_final")
    assert deck.index("label           strength_done") > final


def test_platen_material_gets_its_own_atom_type(tmp_path):
    path = tiny_study(tmp_path, [
        ("  wall:      {density: 8000, young: 2.0e8, poisson: 0.25}",
         "  wall:      {density: 8000, young: 2.0e8, poisson: 0.25}\n"
         "  steel:     {density: 7800, young: 5.0e8, poisson: 0.3}"),
        (STRENGTH_LINE[0], STRENGTH_LINE[0] + "\n  strength: {platen_speed: 0.05, "
         "platen_material: steel}")])
    job = job_of(path)
    setup = json.loads(render_job(job)["setup.json"])
    atoms = [Atom(1, 1, 0.001, 3500.0, (0.0, 0.0, 0.001))]
    deck = R.render(setup, P.plan(setup, "full"), atoms)[R.DECK]
    assert "# atom types: 1 material1, 2 material2, 3 wall, 4 steel" in deck
    assert "platen_a.stl type 4" in deck and "lower_punch.stl type 3" in deck
    assert "youngsModulus peratomtype 250000000.0 250000000.0 200000000.0 500000000.0" in deck
    assert "hard_particles yes" not in deck  # 5e8 is in LIGGGHTS's range


# ------------------------------------------------------------------ metrics


def spheres(rows: list[tuple[int, float, float, float, float]]) -> pd.DataFrame:
    """A particle state from (id, radius, x, y, z) rows."""
    return pd.DataFrame(rows, columns=["id", "radius", "x", "y", "z"])


def test_tensile_strength_of_a_disc():
    # F = 100 N on a disc of D = 20 mm, t = 10 mm: 2 F / (pi D t) = 318 310 Pa
    assert M.tensile_strength(100.0, 0.02, 0.01) == pytest.approx(2e2 / (math.pi * 2e-4))
    assert M.tensile_strength(100.0, 0.02, 0.01) == pytest.approx(318309.886, rel=1e-9)


def test_compact_size_from_the_particles():
    # two overlapping spheres of radius 1 at x = -0.9 and 0.9, z = 1: centroid on the axis,
    # farthest surface 1.9 from it, bottom 0, top 2
    d, t = M.compact_size(spheres([(1, 1.0, -0.9, 0.0, 1.0), (2, 1.0, 0.9, 0.0, 1.0),
                                   (3, 0.5, 50.0, 0.0, 0.5)]))  # a stray sphere is not it
    assert d == pytest.approx(3.8) and t == pytest.approx(2.0)


def test_fragments_and_broken_contacts():
    # a chain 1-2-3 (overlapping), a pair 4-5, a single 6
    start = spheres([(1, 1.0, 0.0, 0, 0), (2, 1.0, 1.9, 0, 0), (3, 1.0, 3.8, 0, 0),
                     (4, 1.0, 10.0, 0, 0), (5, 1.0, 11.9, 0, 0), (6, 1.0, 20.0, 0, 0)])
    assert M.contact_set(start) == {(1, 2), (2, 3), (4, 5)}
    assert M.fragments(start) == [3, 2, 1]
    # 3 moves away from 2, and 5 is gone: two contacts broken
    later = spheres([(1, 1.0, 0.0, 0, 0), (2, 1.0, 1.9, 0, 0), (3, 1.0, 4.5, 0, 0),
                     (4, 1.0, 10.0, 0, 0), (6, 1.0, 20.0, 0, 0)])
    assert M.broken_contacts(start, later) == 2
    assert M.fragments(later) == [2, 1, 1, 1]
    assert M.broken_contacts(start, start) == 0
    assert M.fragments(spheres([])) == []


def test_weight_and_friction_limit():
    out = M.gravity_and_friction(0.01, [0.0, 0.0, -9.81], 0.5)
    assert out == {"strength_weight": pytest.approx(0.0981),
                   "strength_friction_limit": pytest.approx(0.04905)}


def test_strength_results_on_a_known_test():
    """A hand-built test: the force rises to 6 N at the third row and falls; a chain of
    three spheres breaks at its middle contact after the peak."""
    dt = 1e-6
    rows = pd.DataFrame({"time": [0.0, 1e-4, 2e-4, 3e-4, 4e-4],
                         "platen_gap": [4.0, 3.9, 3.8, 3.7, 3.6],
                         "platen_force": [0.0, 2.0, 6.0, 4.0, 1.0],
                         "lower_punch_shear": [0.0, 0.1, 0.2, 0.3, 0.1],
                         "lower_punch_force": [0.02, 0.02, 0.05, 0.03, 0.02]})
    start = spheres([(1, 1.0, -1.0, 0.0, 1.0), (2, 1.0, 0.9, 0.0, 1.0),
                     (3, 1.0, 2.8, 0.0, 1.0)])
    states = pd.concat([
        start.assign(step=100), start.assign(step=200),
        spheres([(1, 1.0, -1.0, 0, 1.0), (2, 1.0, 0.9, 0, 1.0), (3, 1.0, 2.8, 0, 1.0)])
        .assign(step=300),
        spheres([(1, 1.0, -1.0, 0, 1.0), (2, 1.0, 0.9, 0, 1.0), (3, 1.0, 3.5, 0, 1.0)])
        .assign(step=400)])
    record = {"end_step": 400, "end_time": 4e-4, "reason": "force_drop"}
    out, curve = M.strength_results(rows, start, states, record, dt=dt, mass=0.002,
                                    gravity=[0, 0, -10.0], friction=0.5)
    assert list(curve["platen_displacement"]) == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    assert out["strength_peak_force"] == 6.0
    assert out["strength_peak_displacement"] == pytest.approx(0.2)
    assert out["strength_peak_time"] == pytest.approx(2e-4)
    # centroid x = 0.9: farthest surface 1.9 + 1 = 2.9 -> D = 5.8; t = 2
    assert out["strength_diameter"] == pytest.approx(5.8)
    assert out["strength_thickness"] == pytest.approx(2.0)
    assert out["tensile_strength"] == pytest.approx(2 * 6.0 / (math.pi * 5.8 * 2.0))
    assert out["strength_contacts_start"] == 2
    assert out["strength_contacts_broken_peak"] == 0
    assert out["strength_contacts_broken_end"] == 1
    assert out["strength_fragments"] == 2 and out["strength_fragment_sizes"] == [2, 1]
    assert out["strength_largest_fragment"] == 2
    assert out["strength_weight"] == pytest.approx(0.02)
    assert out["strength_friction_limit"] == pytest.approx(0.01)
    assert out["strength_lower_punch_shear_at_peak"] == pytest.approx(0.2)
    assert out["strength_lower_punch_load_at_peak"] == pytest.approx(0.05)
    assert out["strength_end_reason"] == "force_drop"
    assert out["strength_end_displacement"] == pytest.approx(0.4)
    assert set(out) == set(M.RESULT_KEYS)
    assert np.isfinite(out["tensile_strength"])


# ------------------------------------------------------------------ stability, converge


def test_refined_strength_job_is_the_job_of_that_timestep(tmp_path):
    from comparison.diagnostics import converge as C
    from comparison.jobs import prepare

    def prepared(root: Path, extra: list[tuple[str, str]]) -> tuple[object, Path]:
        root.mkdir()
        path = tiny_study(root, [STRENGTH_LINE, *extra])
        job = job_of(path)
        (_, d, _), = prepare([job], root / "jobs")
        return job, d

    _, d = prepared(tmp_path / "a", [])
    fine_job, fine_dir = prepared(tmp_path / "b", [("{id: 17, timestep: {MP: 2.0e-6}",
                                                    "{id: 17, timestep: {MP: 1.0e-6}")])
    setup = json.loads((d / "setup.json").read_text())
    refined = C.refined_setup(setup, 2)
    assert refined["job_id"] == fine_job.job_id
    assert refined["derived"] == json.loads((fine_dir / "setup.json").read_text())["derived"]
    level = C.prepare_level(d, tmp_path / "conv", 2)
    assert (level / "platen_b.stl").read_bytes() == (d / "platen_b.stl").read_bytes()
    assert step_plan(refined).strength.max_steps == 2 * step_plan(setup).strength.max_steps


def test_converge_judges_the_strength_metrics_of_a_test_only():
    from comparison.diagnostics import converge as C

    base = dict(max_punch_force=100.0, eliminated_contacts_percent=2.0, porosity_initial=0.6,
                porosity_final=0.2, stable=True, instability_gap=None,
                peak_kinetic_energy=1.0, peak_kinetic_energy_rotational=0.5, wall_time=1.0)
    coarse = {"status": "ok", **base, "strength_peak_force": 10.0, "tensile_strength": 1e5,
              "strength_peak_displacement": 1e-4, "strength_stable": True}
    fine = {**coarse, "strength_peak_force": 10.2, "tensile_strength": 1.06e5}
    rows = {r["metric"]: r["verdict"] for r in C.table([coarse, fine], strength=True)}
    assert rows["strength_peak_force"] == "converged"  # 2 % < 3 %
    assert rows["tensile_strength"] == "not converged"  # 6 %
    assert rows["strength_stable"] == "converged"
    assert "strength_peak_force" not in {r["metric"] for r in C.table([coarse, fine])}


def test_energy_flags_for_the_strength_rows():
    from comparison.measure import stability

    n = 40
    time = np.arange(n) * 1e-3
    setup = {"spec": {"materials": {"m": {"density": 1000.0}}},
             "derived": {"solid_volume": 1e-6, "mass_fractions": {"m": 1.0},
                         "rayleigh_time": 1e-5,
                         "schedule": [{"name": "rest", "start": 0.0, "end": 0.0},
                                      {"name": "strength", "start": 0.0, "end": 0.04}],
                         "strength": {}}}
    gap = 0.02 - 0.02 * time  # closing at 0.02 m/s
    quiet = pd.DataFrame({"time": time, "platen_gap": gap, "platen_force": np.full(n, 50.0),
                          "kinetic_energy": np.full(n, 1e-9)})
    out = stability.of_strength(quiet, setup)
    assert set(out) == set(stability.STRENGTH_RESULT_KEYS)
    assert out["strength_stable"] is True
    growing = quiet.assign(kinetic_energy=1e-9 * np.exp(np.arange(n) / 2.0))
    out = stability.of_strength(growing, setup)
    assert out["strength_stable"] is False and out["strength_instability_gap"] is not None
    assert stability.of_strength(quiet, {**setup, "derived": {
        k: v for k, v in setup["derived"].items() if k != "strength"}})["strength_stable"] is None


# ------------------------------------------------------------------ processes as data


def test_the_process_as_data(tmp_path):
    from comparison.inputs.process import moving_meshes, process_stages, speed_along

    (tmp_path / "a").mkdir()
    plain = process_stages(resolved_setup(job_of(tiny_study(tmp_path / "a"))))
    assert [(s.name, s.motions, s.removes, s.stop) for s in plain] == [
        ("settling", {}, (), "time"),
        ("compaction", {"upper_punch": (0.0, 0.0, -0.5)}, (), "time"),
        ("retraction", {"upper_punch": (0.0, 0.0, 0.5)}, (), "time"),
        ("rest", {}, ("matrix",), "time"),
    ]
    (tmp_path / "b").mkdir()
    test = process_stages(resolved_setup(job_of(tiny_with(tmp_path / "b"))))
    assert [s.name for s in test][-1] == "strength"
    assert test[-1].motions == {"platen_a": (0.05, 0.0, 0.0), "platen_b": (-0.05, 0.0, 0.0)}
    assert test[-1].stop == "force_drop"
    axes = moving_meshes(test)
    assert axes == {"upper_punch": (0.0, 0.0, -1.0), "platen_a": (1.0, 0.0, 0.0),
                    "platen_b": (-1.0, 0.0, 0.0)}
    assert speed_along((0.0, 0.0, 0.25), axes["upper_punch"]) == -0.25


def test_the_strength_campaign_config():
    study = load_study(Path(__file__).parent.parent / "configs" / "strength.yaml")
    assert {name: p.count for name, p in study.psds.items()} == {"MP": 556, "MP346": 346}
    assert study.process.creation == "shared" and len(study.seeds) == 3
    assert study.process.strength is not None
    assert len(expand(study)) == 36


def test_broken_contacts_per_particle():
    start = spheres([(1, 1.0, 0.0, 0, 0), (2, 1.0, 1.9, 0, 0), (3, 1.0, 3.8, 0, 0)])
    later = spheres([(1, 1.0, 0.0, 0, 0), (2, 1.0, 1.9, 0, 0), (3, 1.0, 4.5, 0, 0)])
    assert M.broken_per_particle(start, later) == {1: 0, 2: 1, 3: 1}


def test_a_test_job_leaves_the_cached_die_counts_alone(tmp_path):
    """Preparing a job with the platens must not add them to another job's facet counts
    (the die's counts are cached and shared between jobs of equal dies)."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    with_test = resolved_setup(job_of(tiny_with(tmp_path / "a")))
    plain = resolved_setup(job_of(tiny_study(tmp_path / "b")))
    assert {"platen_a", "platen_b"} <= set(with_test["derived"]["facets"])
    assert set(plain["derived"]["facets"]) == {"matrix", "lower_punch", "upper_punch"}
    assert "platen_a" not in plain["derived"]["files"]


def test_the_peak_is_that_of_the_force_averaged_over_the_window():
    """A plateau of 1 N with one row of 3 N: the raw peak is the spike, the averaged
    curve's peak is the plateau plus the spike's share of a window; a window narrower
    than a row gives the rows back; the ends average over fewer rows."""
    x = np.arange(101) * 1e-5  # 0.01 mm of closure per row
    force = np.ones_like(x)
    force[50] = 3.0
    curve = pd.DataFrame({"time": x, "platen_displacement": x, "platen_force": force})
    top = M.peak(curve, M.smoothed_force(curve, window=1.05e-4))  # rows 45..55: 11 rows
    assert top["strength_peak_force_raw"] == 3.0
    assert top["strength_peak_force"] == pytest.approx(1.0 + 2.0 / 11)
    assert M.peak(curve, M.smoothed_force(curve, window=1e-6))["strength_peak_force"] == 3.0
    ramp = curve.assign(platen_force=x / x[-1])
    smooth = M.smoothed_force(ramp, window=1.05e-4)
    assert smooth[50] == pytest.approx(0.5)
    assert smooth[-1] == pytest.approx(np.mean(ramp["platen_force"].iloc[-6:]))


def test_the_plateau_force():
    """A ramp to a plateau: the plateau is the mean force from the first row at which the
    averaged force reaches half its peak; a test whose force never rises has none."""
    x = np.arange(11) * 1e-3
    force = np.array([0.0, 0.5, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0])
    curve = pd.DataFrame({"time": x, "platen_displacement": x, "platen_force": force})
    # a window narrower than a row: the rows themselves
    got = M.plateau(curve, M.smoothed_force(curve, window=1e-5))
    assert got["strength_plateau_from"] == pytest.approx(2e-3)  # 1.0 N = half of 2 N
    assert got["strength_plateau_force"] == pytest.approx(np.mean(force[2:]))
    zero = curve.assign(platen_force=0.0)
    flat = M.plateau(zero, M.smoothed_force(zero))
    assert flat == {"strength_plateau_force": None, "strength_plateau_from": None}


def test_a_row_at_the_window_edge_is_in_it_whatever_its_round_off():
    """Evenly spaced rows, the half window a whole number of rows: the edge rows count,
    whether their closure is written a hair above or below the exact value."""
    x = np.arange(21) * 1e-5
    force = np.zeros_like(x)
    force[[5, 15]] = 1.0  # exactly 5 rows either side of row 10
    for jitter in (-1e-12, 0.0, 1e-12):
        shifted = x.copy()
        shifted[[5, 15]] += np.array([-jitter, jitter])
        curve = pd.DataFrame({"time": x, "platen_displacement": shifted, "platen_force": force})
        assert M.smoothed_force(curve, window=1e-4)[10] == pytest.approx(2.0 / 11)
