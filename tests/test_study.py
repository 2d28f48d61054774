"""Loading and validating study files: the 2018 study, and every kind of bad input."""

from __future__ import annotations

import dataclasses

import pytest
from conftest import DEMO, STUDY, assert_located

from comparison.config.errors import InputError
from comparison.config.study import load_study, schema_reference


def test_study_2018_matches_the_paper(study):
    assert [s.id for s in study.setups] == list(range(1, 18))
    assert set(study.psds) == {"MP", "UD", "ND"}
    assert study.laws == ("sjkr", "sjkr2", "linear")
    assert study.simulators == ("yade", "liggghts")
    m1, m2, wall = (study.materials[k] for k in ("material1", "material2", "wall"))
    assert (m1.density, m2.density, wall.density) == (3500, 3000, 8000)
    assert m1.young == m2.young == 2.5e8 and wall.young == 2.0e8
    assert m1.poisson == m2.poisson == wall.poisson == 0.25
    assert study.mixture == {"material1": 0.8, "material2": 0.2}
    i = study.interactions
    assert (i.friction, i.restitution, i.rolling_friction) == (0.5, 0.2, 0.0)
    assert i.cohesion_energy_density == 3e6 and i.wall_cohesion is False
    g, p = study.geometry, study.process
    assert (g.die_diameter, g.initial_gap) == (0.022, 0.025)
    assert (p.compaction_gap, p.retraction_gap, p.rest_time, p.save_interval) == (
        0.008, 0.016, 0.05, 0.001)
    by_id = {s.id: s for s in study.setups}
    assert by_id[2].timestep == {"MP": 2e-6, "UD": 1e-6, "ND": 1e-6}
    assert [by_id[k].tolerance for k in (7, 2, 8, 9)] == [1e-6, 1e-5, 1e-4, 1e-3]
    assert [by_id[k].punch_speed for k in range(10, 18)] == [
        0.0001, 0.0005, 0.001, 0.005, 0.01, 0.05, 0.1, 0.5]


def test_demo_is_a_subset_of_the_study(study):
    """The demo is setup 17 on MP of the study, with one change of protocol: the bed is
    settled once and compacted in both codes (creation: shared)."""
    demo = load_study(DEMO)
    assert [s.id for s in demo.setups] == [17]
    full = next(s for s in study.setups if s.id == 17)
    assert demo.setups[0] == dataclasses.replace(full, timestep={"MP": full.timestep["MP"]})
    assert set(demo.psds) == {"MP"} and len(demo.seeds) == 2
    assert demo.laws == study.laws and demo.simulators == study.simulators
    assert demo.process.creation == "shared" and study.process.creation == "per-simulator"
    assert demo.materials == study.materials
    assert dataclasses.replace(demo.process, creation=study.process.creation) == study.process
    assert demo.psds["MP"] == study.psds["MP"]


def test_include_selects_the_jobs_of_any_rule(broken):
    from comparison.jobs import expand

    path = broken("seeds: [1, 2, 3]", "seeds: [1, 2, 3]\ninclude:\n"
                  "  - {simulators: [liggghts], setups: [16, 17], psds: [MP]}\n"
                  "  - {simulators: [yade], setups: [17], psds: [MP, UD], seeds: [1],"
                  " laws: [sjkr]}")
    got = {(j.setup.id, j.psd, j.law, j.simulator, j.seed) for j in expand(load_study(path))}
    want = {(x, "MP", law, "liggghts", seed) for x in (16, 17)
            for law in ("sjkr", "sjkr2", "linear") for seed in (1, 2, 3)}
    want |= {(17, psd, "sjkr", "yade", 1) for psd in ("MP", "UD")}
    assert got == want


def test_include_does_not_change_job_ids(study, broken):
    from comparison.jobs import expand

    path = broken("seeds: [1, 2, 3]", "seeds: [1, 2, 3]\ninclude:\n  - {setups: [17]}")
    narrowed = {j.job_id for j in expand(load_study(path))}
    assert narrowed == {j.job_id for j in expand(study) if j.setup.id == 17}


def test_include_matching_no_job_is_an_error(broken):
    path = broken("seeds: [1, 2, 3]", "seeds: [1, 2, 3]\ninclude:\n"
                  "  - {setups: [], simulators: [yade]}")
    with pytest.raises(InputError) as info:
        load_study(path)
    assert_located(info.value, path, "include", "no job matches")


def test_objects_are_frozen(study):
    with pytest.raises(AttributeError):
        study.name = "x"
    with pytest.raises(TypeError):
        study.materials["new"] = study.materials["wall"]


def test_schema_reference_documents_units():
    ref = schema_reference()
    assert "`die_diameter`" in ref and "[m]" in ref and "[J/m^3]" in ref


BAD = [
    # (old, new, key in message, words in message)
    ("  friction: 0.5 ", "  friction: 0.5\n  frictoin: 0.4 ", "interactions.frictoin",
     "unknown key"),
    ("die_diameter: 0.022", "die_diameter: '22 mm'", "geometry.die_diameter", "must be a number"),
    ("die_diameter: 0.022", "die_diameter: 0", "geometry.die_diameter", "> 0"),
    ("die_height: 0.030", "die_height: -0.03", "geometry.die_height", "> 0"),
    ("count: 556", "count: 0", "psds.MP.count", "> 0"),
    ("count: 556", "count: 556.5", "psds.MP.count", "an integer"),
    ("{id: 2,  timestep: {MP: 2.0e-6,", "{id: 2,  timestep: {MP: 2.0e-4,",
     "setups[1].timestep.MP", "Rayleigh"),
    ("{id: 3,  timestep: {MP: 3.125e-6,", "{id: 3,  timestep: {MP: 3.0e-6,",
     "setups[2].timestep.MP", "divide save_interval"),
    ("rayleigh_percent: 5,", "rayleigh_percent: 105,", "setups[0].rayleigh_percent",
     "[0, 100]"),
    ("max_punch_force_percent: 5.0", "max_punch_force_percent: -5.0",
     "margins.max_punch_force_percent", "[0, 100]"),
    ("mixture: {material1: 0.8, material2: 0.2}", "mixture: {material1: 0.8, material2: 0.3}",
     "mixture", "sum to 1"),
    ("mass_fractions: [1.0]", "mass_fractions: [0.9]", "psds.MP.mass_fractions", "sum to 1"),
    ("mass_fractions: [1.0]", "mass_fractions: [0.5, 0.5]", "psds.MP.mass_fractions",
     "one fraction per diameter"),
    ("laws: [sjkr, sjkr2, linear]", "laws: [sjkr, jkr]", "laws[1]", "allowed"),
    ("simulators: [yade, liggghts]", "simulators: [yade, edem]", "simulators[1]", "allowed"),
    ("tolerance: 1.0e-6", "tolerance: 0.0", "setups[6].tolerance", "> 0"),
    ("tolerance: 1.0e-6", "tolerance: -1.0e-6", "setups[6].tolerance", "> 0"),
    ("tolerance: 1.0e-3", "tolerance: 0.02", "setups[8].tolerance", "metres"),
    ("compaction_gap: 0.008", "compaction_gap: 0.030", "process.compaction_gap",
     "cannot happen"),
    ("retraction_gap: 0.016", "retraction_gap: 0.006", "process.retraction_gap",
     "cannot happen"),
    ("retraction_gap: 0.016", "retraction_gap: 0.040", "process.retraction_gap",
     "cannot happen"),
    ("initial_gap: 0.025", "initial_gap: 0.035", "geometry.initial_gap", "above the matrix"),
    ("punch_speed: 0.5}", "punch_speed: 0}", "setups[16].punch_speed", "> 0"),
    ("wall_material: wall", "wall_material: steel", "wall_material", "unknown material"),
    ("poisson: 0.25}\n  material2", "poisson: 0.7}\n  material2",
     "materials.material1.poisson", "[0, 0.5)"),
    ("restitution: 0.2", "restitution: 0.0", "interactions.restitution", "(0.05, 1]"),
    ("seeds: [1, 2, 3]", "seeds: [1, 1]", "seeds", "repeat"),
    ("seeds: [1, 2, 3]", "seeds: []", "seeds", "empty"),
    ("  diameter: 0.020 ", "  diameter: 0.0216 ", "factory.diameter", "die polygon"),
    ("contact_times: [0.01, 0.05]", "contact_times: [0.05, 0.01]", "process.contact_times",
     "t1 < t2"),
    ("mass_distribution: uniform", "mass_distribution: lognormal", "psds.UD.mass_distribution",
     "allowed"),
    ("{id: 2, ", "{id: 1, ", "setups[1].id", "repeats"),
    ("name: ramirez-aragon-2018\n", "", "name", "missing required key"),
    ("seeds: [1, 2, 3]", "seeds: [1, 2, 3]\ninclude:\n  - {setups: [17, 18]}",
     "include[0].setups[1]", "not among the study's setups"),
    ("seeds: [1, 2, 3]", "seeds: [1, 2, 3]\ninclude:\n  - {simulators: [edem]}",
     "include[0].simulators[0]", "allowed"),
    ("seeds: [1, 2, 3]", "seeds: [1, 2, 3]\ninclude:\n  - {psds: [MP], setupz: [1]}",
     "include[0].setupz", "unknown key"),
]


@pytest.mark.parametrize(("old", "new", "key", "words"), BAD, ids=[b[2] for b in BAD])
def test_bad_input_names_file_line_key(broken, old, new, key, words):
    path = broken(old, new)
    with pytest.raises(InputError) as info:
        load_study(path)
    assert_located(info.value, path, key, words)


def test_line_number_points_at_the_key(broken):
    path = broken("die_height: 0.030", "die_height: -1.0")
    with pytest.raises(InputError) as info:
        load_study(path)
    line = path.read_text().splitlines()[info.value.line - 1]
    assert line.strip().startswith("die_height:")


@pytest.mark.parametrize(
    ("text", "words"),
    [("", "empty"), ("name: [unclosed\n", "not valid YAML"), ("- a\n- b\n", "must be a mapping"),
     ("name: x\nname: y\n", "duplicate key"), ("a: !!python/object:os.system x\n", "tag")],
)
def test_unloadable_files(tmp_path, text, words):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_study(path)
    assert words in info.value.render()


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_study(tmp_path / "nope.yaml")


def test_study_file_is_safe_loaded():
    assert "!!python" not in STUDY.read_text()


def test_docs_reference_is_current():
    from conftest import ROOT

    text = (ROOT / "docs" / "study-file.md").read_text()
    assert schema_reference() in text
