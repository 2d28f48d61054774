"""Loading contact scenario files: every kind of bad input is located and explained."""

from __future__ import annotations

import dataclasses

import pytest
from conftest import ROOT, assert_located

from comparison.config.errors import InputError
from comparison.config.sections import SWITCHES, Interactions, Switches
from comparison.contact import physics
from comparison.contact.scenario import Scenario, load_scenario, rayleigh_time

BASE = ROOT / "configs" / "contact" / "head_on_sphere_sphere.yaml"
WALL = ROOT / "configs" / "contact" / "head_on_sphere_wall.yaml"

BAD = [
    # (base, old, new, key in message, words in message)
    (BASE, "dt: 1.0e-7 ", "dt: 1.0e-4 ", "dt", "above the Rayleigh time"),
    (BASE, "dt: 1.0e-7 ", "dt: 2.0e-5 ", "dt", "1.236e-05 s of bodies[0]"),
    (BASE, "dt: 1.0e-7 ", "dt: 0 ", "dt", "> 0"),
    (BASE, "dt: 1.0e-7 ", "dt: '0.1 us' ", "dt", "must be a number"),
    (BASE, "dt: 1.0e-7 ", "dt: .nan ", "dt", "finite"),
    (BASE, "law: sjkr2", "law: jkr", "law", "allowed"),
    (BASE, "friction_cap: null", "friction_cap: coulomb", "friction_cap", "allowed"),
    (BASE, "duration: 1.0e-4 ", "duration: -1.0e-4 ", "duration", "> 0"),
    (BASE, "duration: 1.0e-4 ", "duration: 5.0e-8 ", "duration", ">= output_interval"),
    (BASE, "output_interval: 1.0e-7 ", "output_interval: 5.0e-8 ", "output_interval",
     ">= dt"),
    (BASE, "output_interval: 1.0e-7 ", "output_interval: 1.5e-7 ", "output_interval",
     "whole number of timesteps"),
    (BASE, "restitution: 0.9", "restitution: 1.5", "restitution", "(0.05, 1]"),
    (BASE, "friction: 0.5", "friction: -0.5", "friction", ">= 0"),
    (BASE, "cohesion_energy_density: 3.0e+6", "cohesion_energy_density: -1",
     "cohesion_energy_density", ">= 0"),
    (BASE, "gravity: [0.0, 0.0, 0.0]", "gravity: [0.0, 0.0]", "gravity", "3"),
    (BASE, "restitution: 0.9", "restitution: 0.9\nrestitutoin: 0.8", "restitutoin",
     "unknown key"),
    (BASE, "restitution: 0.9\n", "", "restitution", "missing required key"),
    (BASE, "young: 4.8e+10", "young: 0", "materials.glass.young", "> 0"),
    (BASE, "poisson: 0.25", "poisson: 0.5", "materials.glass.poisson", "[0, 0.5)"),
    (BASE, "density: 2500.0", "density: -2500.0", "materials.glass.density", "> 0"),
    (BASE, "materials:\n  glass: {young: 4.8e+10, poisson: 0.25, density: 2500.0}",
     "materials: {}", "materials", "empty"),
    (BASE, "radius: 0.01\n    material: glass\n    position: [-0.0101",
     "radius: -0.01\n    material: glass\n    position: [-0.0101", "bodies[0].radius", "> 0"),
    (BASE, "material: glass\n    position: [0.0101", "material: steel\n    position: [0.0101",
     "bodies[1].material", "unknown material"),
    (BASE, "  - shape: sphere\n    radius: 0.01\n    material: glass\n    position: [0.0101",
     "  - shape: cube\n    radius: 0.01\n    material: glass\n    position: [0.0101",
     "bodies[1].shape", "allowed"),
    (BASE, "velocity: [5.0, 0.0, 0.0]", "velocity: [5.0, 0.0, 0.0]\n    spin: 1",
     "bodies[0].spin", "unknown key"),
    (BASE, "  - shape: sphere\n    radius: 0.01\n    material: glass\n    position: [0.0101, "
     "0.0, 0.0]\n    velocity: [-5.0, 0.0, 0.0]\n", "", "bodies", "exactly two bodies"),
    (WALL, "  - shape: sphere\n    radius: 0.01\n    material: glass\n",
     "  - shape: wall\n    material: steel\n    point: [0, 0, 1]\n    normal: [0, 0, 1]\n"
     "  - shape: sphere\n    radius: 0.01\n    material: glass\n", "bodies", "two bodies"),
    (WALL, "normal: [0.0, 0.0, 1.0]", "normal: [0.0, 0.0, 0.0]", "bodies[1].normal",
     "zero vector"),
    (WALL, "dt: 1.0e-7", "dt: 1.0e-3", "dt", "Rayleigh"),
    # the interaction switches, a study's keys
    (BASE, "restitution: 0.9", "restitution: 0.9\nyade_secant_shear: 1", "yade_secant_shear",
     "true or false"),
    (BASE, "restitution: 0.9", "restitution: 0.9\nyade_secant_sheer: false",
     "yade_secant_sheer", "yade_secant_shear"),  # the fix lists the allowed keys
    (BASE, "restitution: 0.9", "restitution: 0.9\nclip_normal_force: 'no'",
     "clip_normal_force", "true or false"),
    (BASE, "restitution: 0.9", "restitution: 0.9\nwall_cohesion: null", "wall_cohesion",
     "true or false"),
]


def _broken(tmp_path, base, old, new):
    text = base.read_text()
    assert old in text, old
    path = tmp_path / "scenario.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(("base", "old", "new", "key", "words"), BAD,
                         ids=[f"{b[3]}-{i}" for i, b in enumerate(BAD)])
def test_bad_scenario_names_file_line_key(tmp_path, base, old, new, key, words):
    path = _broken(tmp_path, base, old, new)
    with pytest.raises(InputError) as info:
        load_scenario(path)
    assert_located(info.value, path, key, words)


def test_every_shipped_scenario_is_well_below_the_rayleigh_time():
    for path in sorted((ROOT / "configs" / "contact").glob("*.yaml")):
        s = load_scenario(path)
        t_r, _ = rayleigh_time(s)
        assert s.dt <= 0.05 * t_r, path.name


def test_rayleigh_time_of_the_glass_sphere():
    s = load_scenario(BASE)
    # pi R / (0.163 nu + 0.8766) sqrt(rho / G), G = E / (2 (1 + nu)) = 1.92e10 Pa
    assert rayleigh_time(s) == (pytest.approx(1.2357601816606381e-05, rel=1e-12), 0)


@pytest.mark.parametrize(("text", "words"), [
    ("", "empty"), ("law: [unclosed\n", "not valid YAML"), ("- a\n", "must be a mapping"),
    ("law: none\nlaw: sjkr\n", "duplicate key"), ("a: !!python/object:os.system x\n", "tag")])
def test_unloadable_scenarios(tmp_path, text, words):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_scenario(path)
    assert words in info.value.render() and str(path) in info.value.render()


def test_missing_scenario(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_scenario(tmp_path / "nope.yaml")


# ------------------------------------------------------------------ the interaction switches


def test_a_scenario_takes_a_studys_switches_with_its_defaults():
    """One definition (config.sections.Switches): the same keys, defaults and docs."""
    assert SWITCHES == ("wall_cohesion", "clip_normal_force", "yade_secant_shear")
    for cls in (Scenario, Interactions):
        assert issubclass(cls, Switches)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for f in dataclasses.fields(Switches):
            assert (fields[f.name].default, fields[f.name].metadata) == (f.default, f.metadata)
    s = load_scenario(BASE)  # no switch in the file: a study's defaults
    assert (s.wall_cohesion, s.clip_normal_force, s.yade_secant_shear) == (False, False, True)


def test_the_report_names_the_shear_history_rule_when_yade_runs_its_own():
    s = load_scenario(BASE)
    assert physics.differences(s) == [] and physics.not_applicable(s) == []
    (d,) = physics.differences(dataclasses.replace(s, yade_secant_shear=False))
    assert d.term == physics.SHEAR_HISTORY == "the shear history rule"
    assert d.key == "yade_secant_shear: false"
    assert "incremental" in d.yade and "secant" in d.liggghts
    assert "cap" in d.effect  # unclipped: YADE's cap on its clipped force, too
    assert d.line().startswith("YADE differs from LIGGGHTS in the shear history rule")
    clipped = dataclasses.replace(s, yade_secant_shear=False, clip_normal_force=True)
    assert "cap" not in physics.differences(clipped)[0].effect
    wall = dataclasses.replace(load_scenario(WALL), yade_secant_shear=False)
    assert physics.differences(wall) == []  # the wall is a LIGGGHTS mesh in both codes
    assert "sphere-sphere contacts only" in physics.not_applicable(wall)[0]
    (facets,) = physics.differences(wall, yade_facets=True)  # the backend's check
    assert facets.term == physics.WALL_CONTACT and "incremental" in facets.yade


def test_the_contact_command_prints_the_difference(tmp_path, monkeypatch, capsys):
    """``cohesion-study contact`` prints each term (no simulator: the run is faked)."""
    from comparison import cli
    from comparison.contact import runner

    monkeypatch.setattr(runner, "run_contacts", lambda items, sim: [tmp_path / "contact.csv"])
    path = tmp_path / "s.yaml"
    path.write_text(BASE.read_text() + "yade_secant_shear: false\n")
    assert cli.main(["contact", str(path), "--simulator", "yade", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "YADE differs from LIGGGHTS in the shear history rule (yade_secant_shear: false)" in out
    assert cli.main(["contact", str(BASE), "--simulator", "yade", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out == ""  # the defaults: nothing differs
