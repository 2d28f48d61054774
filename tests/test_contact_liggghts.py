"""The LIGGGHTS contact backend: rendered decks, dump parser, physics checks, failures.

Every test that runs LIGGGHTS runs it for real (one run takes ~0.4 s).

Golden files: ``tests/golden/contact_liggghts/<config stem>/`` holds the rendered
input set of every ``configs/contact/*.yaml`` (and ``<stem>+wall_cohesion/`` for
the wall-cohesion variant of the wall configs, ``<stem>+clip_normal_force/`` for
the clipped variant of the oblique ones); ``dump.small`` is a small real
LIGGGHTS dump for the parser tests. Regenerate all of them after an intended
change with::

    COHESION_STUDY_REGEN_GOLDEN=1 .venv/bin/pytest tests/test_contact_liggghts.py -k golden

and review the diff before committing.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd
import pytest

from comparison import laws
from comparison.config.errors import ReadError, SimulationFailed
from comparison.config.sections import Material
from comparison.contact.layout import wall_square
from comparison.contact.runner import COLUMNS, expected_columns, run_contact
from comparison.contact.scenario import (
    Scenario,
    SphereBody,
    WallBody,
    load_scenario,
)
from comparison.inputs.geometry import planes
from comparison.liggghts import contact as lb
from comparison.liggghts import deck as lr
from comparison.liggghts import io as LIO

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = sorted((ROOT / "configs" / "contact").glob("*.yaml"))
GOLDEN = Path(__file__).resolve().parent / "golden" / "contact_liggghts"
REGEN = os.environ.get("COHESION_STUDY_REGEN_GOLDEN") == "1"

GLASS = Material(young=4.8e10, poisson=0.25, density=2500.0)
#: The 2018 study's MP material (d = 2.1 mm).
MP = Material(young=2.5e8, poisson=0.25, density=3500.0)
R_GLASS = 0.01
R_MP = 1.05e-3
COHESIVE = ("sjkr", "sjkr2", "sjkr2_paper", "linear")


def sphere(
    position, velocity=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0), radius=R_GLASS, material="glass"
) -> SphereBody:
    return SphereBody("sphere", radius, material, tuple(position), tuple(velocity), tuple(omega))


def floor(material="glass") -> WallBody:
    return WallBody("wall", material, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))


def scenario(bodies, **kw) -> Scenario:
    base = dict(
        law="none",
        dt=1e-7,
        duration=1e-4,
        output_interval=1e-7,
        restitution=1.0,
        friction=0.5,
        cohesion_energy_density=0.0,
        gravity=(0.0, 0.0, 0.0),
        materials={"glass": GLASS, "mp": MP},
        bodies=tuple(bodies),
        friction_cap=None,
    )
    base.update(kw)
    return Scenario(**base)


def head_on_pair(v=5.0, **kw) -> Scenario:
    gap = 1e-4
    return scenario(
        [sphere((-R_GLASS - gap, 0, 0), (v, 0, 0)), sphere((R_GLASS + gap, 0, 0), (-v, 0, 0))], **kw
    )


def head_on_wall(v=5.0, **kw) -> Scenario:
    return scenario([sphere((0, 0, R_GLASS + 2e-4), (0, 0, -v)), floor()], duration=1.5e-4, **kw)


def mass(radius, material) -> float:
    return 4.0 / 3.0 * math.pi * radius**3 * material.density


def contact_interval(t, gap) -> tuple[float, float]:
    """Start and end of the first contact from the unclipped overlap ``gap``, interpolated."""
    pos = gap > 0
    i0 = int(np.argmax(pos))
    i1 = i0 + int(np.argmax(~pos[i0:]))
    assert i0 > 0 and i1 > i0 and not pos[-1], "need one complete contact inside the run"

    def cross(i):
        return t[i - 1] + (t[i] - t[i - 1]) * (0.0 - gap[i - 1]) / (gap[i] - gap[i - 1])

    return cross(i0), cross(i1)


# ------------------------------------------------------------------ rendering


def _golden_cases():
    cases = [(p.stem, p, False) for p in CONFIGS]
    for p in CONFIGS:
        if isinstance(load_scenario(p).bodies[1], WallBody):
            cases.append((f"{p.stem}+wall_cohesion", p, True))
    for p in CONFIGS:
        if p.stem.startswith("oblique"):
            cases.append((f"{p.stem}+clip_normal_force", p, False))
    return cases


def test_configs_exist():
    names = {p.stem for p in CONFIGS}
    assert {
        "head_on_sphere_sphere",
        "oblique_spin_sphere_sphere",
        "head_on_sphere_wall",
        "oblique_spin_sphere_wall",
        "cohesive_pair_at_rest",
    } <= names


@pytest.mark.parametrize(
    ("name", "path", "wall_cohesion"), _golden_cases(), ids=[c[0] for c in _golden_cases()]
)
def test_rendered_decks_match_golden(name, path, wall_cohesion):
    scenario = load_scenario(path)
    if name.endswith("+clip_normal_force"):
        scenario = dataclasses.replace(scenario, clip_normal_force=True)
    files = lb.render(scenario, wall_cohesion=wall_cohesion)
    folder = GOLDEN / name
    if REGEN:
        shutil.rmtree(folder, ignore_errors=True)
        lr.write_files(files, folder)
    assert sorted(p.name for p in folder.iterdir()) == sorted(files), "file set changed"
    for fname, text in files.items():
        assert text == (folder / fname).read_text(), f"{name}/{fname} differs from golden"


def test_render_is_deterministic_and_in_memory(tmp_path):
    s = load_scenario(ROOT / "configs" / "contact" / "oblique_spin_sphere_wall.yaml")
    a = lb.render(s)
    assert a == lb.render(s)
    assert set(a) == {lb.DECK, lb.DATA, lb.WALL_STL}
    assert not list(tmp_path.iterdir())
    written = lr.write_files(a, tmp_path)
    assert [p.name for p in written] == list(a)
    with pytest.raises(ValueError, match="plain file name"):
        lr.write_files({"../x": ""}, tmp_path)


def test_template_is_strict():
    with pytest.raises(jinja2.UndefinedError):
        lr.render_template("contact.in.j2", title="t")


def test_fmt_is_exact():
    for x in (0.01, 1e-7, 4.8e10, 1 / 3, -0.0101, 2.0**-60, 0.0):
        assert float(lr.fmt(x)) == x
    assert lr.fmt(-0.0) == "0.0"
    assert lr.fmt(3) == "3"
    with pytest.raises(ValueError):
        lr.fmt(float("nan"))
    with pytest.raises(TypeError):
        lr.fmt(True)


@pytest.mark.parametrize("law", laws.LAW_NAMES)
@pytest.mark.parametrize("cap", [None, *laws.CAP_NAMES])
def test_model_lines_follow_laws_mapping(law, cap):
    k = 3e6
    model = lr.granular_model(law, cap, k)
    mapping = laws.liggghts_cohesion(law, cap, k)
    pair = model.pair_style()
    wall_plain = model.wall_gran("w", ["m"])
    wall_coh = model.wall_gran("w", ["m"], cohesion=True)
    assert pair.split()[:6] == ["pair_style", "gran", "model", "hertz", "tangential", "history"]
    assert "cohesion" not in wall_plain and "tangential_reduce" not in wall_plain
    if mapping.model is None:
        assert "cohesion" not in pair and wall_coh == wall_plain
    else:
        assert f"cohesion {mapping.model}" in pair and f"cohesion {mapping.model}" in wall_coh
        assert ("tangential_reduce on" in pair) == mapping.tangential_reduce
        # LIGGGHTS parses wall/gran settings after its mesh keywords
        assert wall_coh.endswith(
            "meshes m" + (" tangential_reduce on" if mapping.tangential_reduce else "")
        )
    assert model.energy_density == mapping.energy_density
    if law == "sjkr2_paper":
        assert model.energy_density == k / 2
    assert "limitForce" not in pair + wall_plain + wall_coh  # LIGGGHTS 3.8's default: off
    clipped = lr.granular_model(law, cap, k, clip=True)
    # a setting of the Hertz normal model: pair and wall alike, after the meshes
    assert clipped.pair_style() == pair + " limitForce on"
    assert clipped.wall_gran("w", ["m"]) == wall_plain + " limitForce on"
    assert clipped.wall_gran("w", ["m"], cohesion=True) == wall_coh + " limitForce on"
    assert clipped.meta()["limit_force"] is True and model.meta()["limit_force"] is False


def test_material_lines_cover_every_type_pair():
    lines = lr.material_lines(
        [4.8e10, 2e11],
        [0.25, 0.3],
        restitution=0.5,
        friction=[[0.1, 0.2], [0.2, 0.3]],
        cohesion_energy_density=1e5,
    )
    text = "\n".join(lines)
    assert "youngsModulus peratomtype 48000000000.0 200000000000.0" in text
    assert "coefficientRestitution peratomtypepair 2 0.5 0.5 0.5 0.5" in text
    assert "coefficientFriction peratomtypepair 2 0.1 0.2 0.2 0.3" in text
    assert "cohesionEnergyDensity peratomtypepair 2 100000.0" in text
    assert "cohesionEnergyDensity" not in "\n".join(
        lr.material_lines([1e7], [0.3], restitution=0.5, friction=0.5)
    )
    with pytest.raises(ValueError, match="symmetric"):
        lr.material_lines(
            [1e7, 1e7], [0.3, 0.3], restitution=[[0.5, 0.4], [0.3, 0.5]], friction=0.5
        )
    assert lr.hardness_lines([4.8e10]) == ["hard_particles  yes"]
    assert lr.hardness_lines([1e6, 1e8]) == ["soft_particles  yes"]
    assert lr.hardness_lines([1e7, 1e9]) == []


def test_wall_square_keeps_contact_inside_one_triangle():
    s = load_scenario(ROOT / "configs" / "contact" / "oblique_spin_sphere_wall.yaml")
    centre, half = wall_square(s)
    n, u, w = planes.plane_basis(s.bodies[1].normal)
    rel = np.asarray(s.bodies[0].position) - centre
    a, b = rel @ u, rel @ w
    assert abs(rel @ n - s.bodies[0].position[2]) < 1e-15
    assert half - abs(a) >= 4 * s.bodies[0].radius and half - abs(b) >= 4 * s.bodies[0].radius
    assert abs(a - b) / math.sqrt(2) >= 4 * s.bodies[0].radius  # far from the shared diagonal


# ------------------------------------------------------------------ parser


def _regen_small_dump(path: Path, tmp: Path) -> None:
    """A real LIGGGHTS dump: 2 spheres, steps 0..6 every 3 (3 snapshots)."""
    s = head_on_pair(duration=6e-7, output_interval=3e-7, law="sjkr2", cohesion_energy_density=3e6)
    lb.simulate(s, tmp)
    shutil.copy(tmp / lb.DUMP, path)


def test_golden_small_dump_is_parsed(tmp_path):
    path = GOLDEN / "dump.small"
    if REGEN:
        _regen_small_dump(path, tmp_path)
    frame = LIO.parse_dump(path)
    assert list(frame.columns) == ["step", *lb.DUMP_COLUMNS]
    assert frame["step"].tolist() == [0, 0, 3, 3, 6, 6]
    assert frame["id"].tolist() == [1, 2] * 3
    assert frame["id"].dtype.kind == "i" and frame["x"].dtype.kind == "f"
    first, last = frame.iloc[0], frame.iloc[-1]
    assert first["x"] == -(R_GLASS + 1e-4) and first["vx"] == 5.0
    assert first["radius"] == R_GLASS and first["mass"] == pytest.approx(
        mass(R_GLASS, GLASS), rel=1e-15
    )
    assert last["x"] == pytest.approx(R_GLASS + 1e-4 - 6 * 1e-7 * 5.0, rel=1e-14)
    assert last["vx"] == -5.0 and last["fx"] == 0.0


def test_parser_rejects_malformed(tmp_path):
    good = (GOLDEN / "dump.small").read_text().splitlines()
    bad = tmp_path / "bad"
    bad.write_text("\n".join(good[:-1]) + "\n")  # last snapshot truncated
    with pytest.raises(ReadError, match="truncated"):
        LIO.parse_dump(bad)
    bad.write_text("\n".join([*good[:9], "1 2 3", *good[10:]]) + "\n")
    with pytest.raises(ReadError, match="expected"):
        LIO.parse_dump(bad)
    bad.write_text("")
    with pytest.raises(ReadError, match="no snapshot"):
        LIO.parse_dump(bad)
    with pytest.raises(ReadError, match="cannot read"):
        LIO.parse_dump(tmp_path / "missing")


def test_contact_frame_needs_every_snapshot():
    s = head_on_pair(duration=6e-7, output_interval=3e-7)
    frame = LIO.parse_dump(GOLDEN / "dump.small")
    out = lb.contact_frame(frame, s)
    assert list(out.columns) == COLUMNS
    assert out["time"].tolist() == [0.0, 3e-7, 6e-7]
    with pytest.raises(ReadError, match="snapshots"):
        lb.contact_frame(frame[frame["step"] < 6], s)


# ------------------------------------------------------------------ running


@pytest.mark.liggghts
def test_dump_timing_force_from_same_step_positions(tmp_path):
    """A dump row at step n: x(n), v(n), and the force from x(n) with v(n-1/2) damping.

    The Hertz force with the half-step velocity v(n-1/2) = v(n) - a(n) dt/2
    reproduces the dumped force to rounding; with the full-step v(n) it does not.
    """
    s = head_on_pair(restitution=0.5)
    f = lb.simulate(s, tmp_path).frame
    c = f[f["overlap"] > 0]
    m = mass(R_GLASS, GLASS)
    fn = c["normal_force"].to_numpy()
    closing = (c["vx1"] - c["vx2"]).to_numpy()
    half = closing + 2.0 * fn / m * s.dt / 2.0  # relative acceleration is -2 Fn/m
    ystar = laws.effective_young(GLASS.young, GLASS.poisson)
    args = (c["overlap"].to_numpy(), ystar, R_GLASS / 2, m / 2, 0.5)

    def model(v):
        return laws.hertz_normal_force(args[0], v, *args[1:])

    peak = fn.max()
    assert np.max(np.abs(model(half) - fn)) < 1e-12 * peak
    assert np.max(np.abs(model(closing) - fn)) > 1e-5 * peak
    assert c["time"].iloc[0] == round(c["time"].iloc[0] / s.dt) * s.dt


@pytest.mark.liggghts
@pytest.mark.parametrize("geometry", ["sphere-sphere", "sphere-wall"])
def test_elastic_impact_matches_analytic_hertz(geometry, tmp_path):
    ystar = laws.effective_young(GLASS.young, GLASS.poisson)
    m = mass(R_GLASS, GLASS)
    if geometry == "sphere-sphere":
        s = head_on_pair(5.0)
        f = lb.simulate(s, tmp_path).frame
        gap = 2 * R_GLASS - (f["x2"] - f["x1"]).to_numpy()
        ref = laws.hertz_impact(ystar, R_GLASS / 2, m / 2, 10.0)
        v_out = (f["vx2"] - f["vx1"]).iloc[-1] / 10.0
    else:
        s = head_on_wall(5.0)
        f = lb.simulate(s, tmp_path).frame
        gap = R_GLASS - f["z1"].to_numpy()
        ref = laws.hertz_impact(ystar, R_GLASS, m, 5.0)
        v_out = f["vz1"].iloc[-1] / 5.0
    t0, t1 = contact_interval(f["time"].to_numpy(), gap)
    # measured: overlap and force ~1e-6, contact time ~2.4e-5 (the 2.8683 constant)
    assert f["overlap"].max() == pytest.approx(ref.max_overlap, rel=1e-2)
    assert f["normal_force"].max() == pytest.approx(ref.peak_force, rel=1e-2)
    assert t1 - t0 == pytest.approx(ref.contact_time, rel=1e-2)
    assert abs(f["overlap"].max() / ref.max_overlap - 1) < 1e-4  # what we actually reach
    assert abs(f["normal_force"].max() / ref.peak_force - 1) < 1e-4
    assert abs((t1 - t0) / ref.contact_time - 1) < 1e-3
    assert v_out == pytest.approx(1.0, abs=1e-5)
    assert f["tangential_force"].abs().max() == 0.0


@pytest.mark.liggghts
@pytest.mark.parametrize("geometry", ["sphere-sphere", "sphere-wall"])
def test_restitution_half(geometry, tmp_path):
    if geometry == "sphere-sphere":
        f = lb.simulate(head_on_pair(5.0, restitution=0.5), tmp_path).frame
        ratio = (f["vx2"] - f["vx1"]).iloc[-1] / 10.0
    else:
        f = lb.simulate(head_on_wall(5.0, restitution=0.5), tmp_path).frame
        ratio = f["vz1"].iloc[-1] / 5.0
    assert f["overlap"].iloc[-1] == 0.0
    # LIGGGHTS's damping beta(e) with the sqrt(5/6) factor: measured 0.49988 / 0.49994
    assert ratio == pytest.approx(0.5, rel=1e-2)
    assert ratio == pytest.approx(0.5, rel=1e-3)


@pytest.mark.liggghts
@pytest.mark.parametrize("law", COHESIVE)
def test_cohesive_pair_settles_at_equilibrium(law, tmp_path):
    s = load_scenario(ROOT / "configs" / "contact" / "cohesive_pair_at_rest.yaml")
    s = dataclasses.replace(s, law=law)
    f = lb.simulate(s, tmp_path).frame
    ystar = laws.effective_young(MP.young, MP.poisson)
    eq = laws.equilibrium_overlap(law, s.cohesion_energy_density, ystar, R_MP, R_MP)
    tail = f["overlap"].iloc[-10:]
    # measured: |rel. error| < 1e-12 for sjkr, sjkr2, linear; ~3e-11 for sjkr2_paper
    assert tail.to_numpy() == pytest.approx(eq, rel=1e-8)
    assert f["normal_force"].iloc[-1] == pytest.approx(
        0.0, abs=1e-9 * laws.cohesion_force(law, s.cohesion_energy_density, eq, R_MP, R_MP)
    )


@pytest.mark.liggghts
@pytest.mark.parametrize("law", COHESIVE)
def test_wall_cohesion_option_settles_at_wall_equilibrium(law, tmp_path):
    s = load_scenario(ROOT / "configs" / "contact" / "cohesive_pair_at_rest.yaml")
    b1 = dataclasses.replace(s.bodies[0], position=(0.0, 0.0, R_MP - 5e-7))
    s = dataclasses.replace(s, law=law, bodies=(b1, floor("mp")))
    ystar = laws.effective_young(MP.young, MP.poisson)
    eq = laws.equilibrium_overlap(law, s.cohesion_energy_density, ystar, R_MP)
    with_coh = lb.simulate(s, tmp_path / "on", wall_cohesion=True)
    assert with_coh.frame["overlap"].iloc[-1] == pytest.approx(eq, rel=1e-8)
    assert with_coh.meta["liggghts"]["wall_cohesion"] is True
    without = lb.simulate(s, tmp_path / "off")
    assert without.meta["liggghts"]["wall_cohesion"] is False
    assert without.frame["overlap"].iloc[-1] == 0.0  # no cohesion: pushed apart


def _oblique_cohesive(cap: str) -> Scenario:
    # MP spheres at 1 m/s normal, 1 m/s tangential, spin: cohesion ~ Hertz force;
    # e = 1 so that no tangential damping is added while sticking (see below)
    return scenario(
        [
            sphere((-R_MP - 2e-6, 0, 0), (0.5, 0.5, 0), (0, 0, 300.0), R_MP, "mp"),
            sphere((R_MP + 2e-6, 0, 0), (-0.5, -0.5, 0), (0, 0, 0), R_MP, "mp"),
        ],
        law="sjkr2",
        cohesion_energy_density=3e6,
        friction=0.3,
        friction_cap=cap,
        dt=2e-7,
        duration=1.2e-4,
        output_interval=2e-7,
    )


def _cap_ratio(frame: pd.DataFrame, cap: str, mu: float) -> np.ndarray:
    c = frame[frame["overlap"] > 0]
    fcoh = laws.cohesion_force("sjkr2", 3e6, c["overlap"].to_numpy(), R_MP, R_MP)
    f_hertz = c["normal_force"].to_numpy() + fcoh  # Hertz + damping
    return c["tangential_force"].to_numpy() / laws.coulomb_cap(mu, f_hertz, fcoh, cap)


@pytest.mark.liggghts
@pytest.mark.parametrize("cap", laws.CAP_NAMES)
def test_tangential_force_bounded_by_cap(cap, tmp_path):
    s = _oblique_cohesive(cap)
    f = lb.simulate(s, tmp_path).frame
    ratio = _cap_ratio(f, cap, s.friction)
    other = _cap_ratio(
        f, "hertz" if cap == "hertz_minus_cohesion" else "hertz_minus_cohesion", s.friction
    )
    assert ratio.max() <= 1.0 + 1e-12  # measured 1 + 3e-15 / 1 + 8e-15
    assert np.sum(ratio > 1.0 - 1e-9) > 100  # it slides, at the cap
    assert other.max() > 5.0  # the other cap would be violated: the caps are told apart


@pytest.mark.liggghts
def test_tangential_damping_exceeds_cap_while_sticking(tmp_path):
    """LIGGGHTS checks the elastic shear force against the cap, then adds damping.

    With e < 1 the total tangential force of a sticking contact can exceed
    mu |Fn| (YADE's Mindlin law does the same). A documented property of both
    codes, not a bug of the backend.
    """
    s = dataclasses.replace(_oblique_cohesive("hertz"), restitution=0.5)
    ratio = _cap_ratio(lb.simulate(s, tmp_path).frame, "hertz", s.friction)
    assert ratio.max() > 1.5


@pytest.mark.liggghts
def test_meta_and_columns(tmp_path):
    s = load_scenario(ROOT / "configs" / "contact" / "head_on_sphere_sphere.yaml")
    run = lb.simulate(s, tmp_path)
    assert list(run.frame.columns) == expected_columns(s)
    assert len(run.frame) == round(s.duration / s.output_interval) + 1
    np.testing.assert_array_equal(run.frame["time"], np.arange(len(run.frame)) * s.dt)
    m = run.meta
    assert m["simulator"] == "liggghts" and m["version"] == "3.8.0"
    assert m["law"] == "sjkr2" and m["friction_cap"] == "hertz_minus_cohesion"
    assert m["dt"] == s.dt and m["cohesion_energy_density"] == 3e6
    assert m["liggghts"]["cohesion"] == "sjkr2" and m["liggghts"]["tangential_reduce"] is True
    assert m["liggghts"]["cohesion_energy_density"] == 3e6
    assert (tmp_path / lb.LOG).exists() and (tmp_path / lb.DECK).exists()


@pytest.mark.liggghts
@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_config_runs_through_the_runner(path, tmp_path):
    csv = run_contact(path, "liggghts", tmp_path)
    frame = pd.read_csv(csv)
    s = load_scenario(path)
    assert list(frame.columns) == expected_columns(s)
    assert (tmp_path / "meta.json").exists()
    if path.stem.startswith(("head_on", "oblique")):  # impacts: they touch and separate
        assert frame["normal_force"].max() > 0 and frame["overlap"].iloc[-1] == 0.0
    else:  # held together by cohesion from the start
        assert (frame["overlap"] > 0).all()


# ------------------------------------------------------------------ failures


def test_sphere_behind_wall_fails_with_reason(tmp_path):
    s = scenario([sphere((0, 0, -0.02)), floor()])
    with pytest.raises(SimulationFailed, match="wrong side of the wall"):
        lb.simulate(s, tmp_path)


def test_deep_initial_overlap_fails_with_reason(tmp_path):
    s = scenario([sphere((0, 0, 0)), sphere((0.005, 0, 0))])
    with pytest.raises(SimulationFailed, match="overlapping by more than half"):
        lb.simulate(s, tmp_path)


@pytest.mark.liggghts
def test_exploding_run_fails_with_reason(tmp_path):
    # spheres at rest overlapping by 10 % of r with a timestep near the Rayleigh time:
    # the first step throws them out of the box
    s = scenario(
        [sphere((-0.0095, 0, 0)), sphere((0.0095, 0, 0))],
        dt=1e-5,
        duration=1e-3,
        output_interval=1e-5,
    )
    with pytest.raises(SimulationFailed) as err:
        lb.simulate(s, tmp_path)
    assert "Lost atoms" in err.value.reason or "non-finite" in err.value.reason
    assert err.value.log == str(tmp_path / lb.LOG)


def test_nonzero_exit_fails_with_reason(tmp_path, monkeypatch):
    monkeypatch.setenv("COHESION_STUDY_LIGGGHTS", shutil.which("false"))
    with pytest.raises(SimulationFailed, match="exited with code 1"):
        lb.simulate(head_on_pair(), tmp_path)


@pytest.mark.liggghts
def test_timeout_fails_with_reason(tmp_path):
    with pytest.raises(SimulationFailed, match="timeout"):
        lb.simulate(head_on_pair(duration=0.05), tmp_path, timeout=0.05)


@pytest.mark.liggghts
def test_nan_history_fails_with_reason(tmp_path, monkeypatch):
    real = lb.parse_dump

    def poisoned(path):
        frame = real(path)
        frame.loc[frame.index[-1], "fx"] = float("nan")
        return frame

    monkeypatch.setattr(lb, "parse_dump", poisoned)
    with pytest.raises(SimulationFailed, match="non-finite"):
        lb.simulate(head_on_pair(duration=1e-6), tmp_path)


@pytest.mark.liggghts
def test_the_command_runs_several_scenarios_each_in_its_own_directory(tmp_path, capsys):
    """``cohesion-study contact A.yaml B.yaml --out DIR``: DIR/A/, DIR/B/; a failed one is
    named on stderr with its reason, the others are written, exit 1; two files with one
    name are refused before anything runs (exit 2)."""
    from comparison.cli import main

    good = ROOT / "configs" / "contact" / "head_on_sphere_wall.yaml"
    text = good.read_text().replace("position: [0.0, 0.0, 0.01005]",
                                    "position: [0.0, 0.0, -0.02]")
    behind = tmp_path / "behind.yaml"
    behind.write_text(text)
    out = tmp_path / "out"
    assert main(["contact", str(good), str(behind), "--simulator", "liggghts",
                 "--out", str(out)]) == 1
    printed = capsys.readouterr()
    assert f"{good}: {out / good.stem / 'contact.csv'}" in printed.out
    assert f"error: {behind}: " in printed.err and "wrong side of the wall" in printed.err
    assert (out / good.stem / "contact.csv").is_file()
    assert (out / good.stem / "meta.json").is_file()
    assert not (out / "behind" / "contact.csv").exists()
    twice = tmp_path / "again"
    twice.mkdir()
    shutil.copy(good, twice / good.name)
    assert main(["contact", str(good), str(twice / good.name), "--simulator", "liggghts",
                 "--out", str(tmp_path / "dup")]) == 2
    assert "same name head_on_sphere_wall" in capsys.readouterr().err
    assert not (tmp_path / "dup").exists()
