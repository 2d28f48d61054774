"""Two-body contact scenarios in the real YADE 2023.02a (each run takes about a second).

Everything goes through ``comparison.contact.runner.run_contact`` (scenario
files written to ``tmp_path``) or, for the options the scenario file has no key
for (wall cohesion, forcing the callback cap), ``yade_backend.simulate``.
Measured accuracies are quoted in the assertions' comments.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from analytic import impact

from comparison import laws
from comparison.config.errors import ReadError, SimulationFailed
from comparison.contact.runner import run_contact, run_contacts
from comparison.contact.scenario import load_scenario
from comparison.yade_backend import contact as yade_backend

GLASS = {"young": 4.8e10, "poisson": 0.25, "density": 2500.0}
STEEL = {"young": 2.0e11, "poisson": 0.3, "density": 7800.0}
MP = {"young": 2.5e8, "poisson": 0.25, "density": 3500.0}
R_GLASS = 0.01
R_MP = 1.05e-3
COHESIVE = ("sjkr", "sjkr2", "sjkr2_paper", "linear")


def sphere(position, radius=R_GLASS, material="glass", velocity=(0, 0, 0), spin=(0, 0, 0)):
    return {
        "shape": "sphere",
        "radius": radius,
        "material": material,
        "position": list(position),
        "velocity": list(velocity),
        "angular_velocity": list(spin),
    }


def wall(material="steel", point=(0, 0, 0), normal=(0, 0, 1)):
    return {"shape": "wall", "material": material, "point": list(point), "normal": list(normal)}


def scenario(
    bodies,
    materials,
    *,
    law="none",
    e=1.0,
    mu=0.5,
    k=0.0,
    dt=1e-7,
    duration=1e-4,
    every=1,
    gravity=(0, 0, 0),
    cap=None,
    clip=True,
    secant=False,
):
    """A scenario document. ``clip`` (``clip_normal_force``) is on and ``secant``
    (``yade_secant_shear``) off here, unlike the scenario defaults: most tests check
    YADE's own (clipped, incremental) Mindlin force."""
    return {
        "law": law,
        "friction_cap": cap,
        "dt": dt,
        "duration": duration,
        "output_interval": every * dt,
        "restitution": e,
        "friction": mu,
        "cohesion_energy_density": k,
        "gravity": list(gravity),
        "materials": materials,
        "bodies": bodies,
        "clip_normal_force": clip,
        "yade_secant_shear": secant,
    }


def write(tmp_path: Path, name: str, doc: dict) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def run(tmp_path: Path, name: str, doc: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """contact.csv (required columns) and the backend's raw output of one run."""
    out = tmp_path / name
    csv = run_contact(write(tmp_path, name, doc), "yade", out)
    return pd.read_csv(csv), pd.read_csv(out / "work-yade" / yade_backend.RAW)


def simulate(tmp_path: Path, name: str, doc: dict, **kw) -> pd.DataFrame:
    """The backend's full frame (with diagnostics), for options the file has no key for."""
    sc = load_scenario(write(tmp_path, name, doc))
    return yade_backend.simulate(sc, tmp_path / f"{name}-work", **kw).frame


def contact_phase(df: pd.DataFrame) -> tuple[float, float, int, int]:
    """Interpolated first-touch and separation times, and the first/last touching rows."""
    touching = np.flatnonzero(df["overlap"].to_numpy() > 0.0)
    i0, i1 = int(touching[0]), int(touching[-1])
    t = df["time"].to_numpy()
    # geometric overlap goes linearly through zero over one step: interpolate it
    ov = _signed_overlap(df)
    t_in = t[i0 - 1] + (t[i0] - t[i0 - 1]) * (-ov[i0 - 1]) / (ov[i0] - ov[i0 - 1])
    t_out = t[i1] + (t[i1 + 1] - t[i1]) * ov[i1] / (ov[i1] - ov[i1 + 1])
    return t_in, t_out, i0, i1


def _signed_overlap(df: pd.DataFrame) -> np.ndarray:
    """The overlap before clipping to 0 (from the positions)."""
    x1 = df[["x1", "y1", "z1"]].to_numpy()
    if "x2" in df.columns:
        x2 = df[["x2", "y2", "z2"]].to_numpy()
        return 2 * R_GLASS - np.linalg.norm(x1 - x2, axis=1)
    return R_GLASS - x1[:, 2]


# ------------------------------------------------------------------ elastic Hertz


@pytest.mark.yade
def test_head_on_sphere_sphere_matches_analytic_hertz(tmp_path):
    doc = scenario(
        [sphere((-0.0101, 0, 0), velocity=(5, 0, 0)), sphere((0.0101, 0, 0), velocity=(-5, 0, 0))],
        {"glass": GLASS},
    )
    df, raw = run(tmp_path, "ss", doc)
    m = 4 / 3 * math.pi * R_GLASS**3 * GLASS["density"]
    ystar = laws.effective_young(GLASS["young"], GLASS["poisson"])
    ana = laws.hertz_impact(ystar, R_GLASS / 2, m / 2, 10.0)
    t_in, t_out, i0, _ = contact_phase(df)
    # measured: max overlap -6e-7, peak force -9e-7, contact time -3e-6 (dt = tc/430)
    assert df["overlap"].max() == pytest.approx(ana.max_overlap, rel=1e-4)
    assert df["normal_force"].max() == pytest.approx(ana.peak_force, rel=1e-4)
    assert t_out - t_in == pytest.approx(ana.contact_time, rel=1e-3)
    # elastic: the spheres leave with their impact speed; no tangential force
    assert df["vx1"].iloc[-1] == pytest.approx(-5.0, rel=1e-6)
    assert df["vx2"].iloc[-1] == pytest.approx(5.0, rel=1e-6)
    assert df["tangential_force"].abs().max() < 1e-9 * ana.peak_force
    # contact force on sphere 1 and on sphere 2 are opposite (Newton's third law)
    assert np.allclose(raw["fx1"], -raw["fx2"], rtol=0, atol=1e-9 * ana.peak_force)
    # rows: t = i * output_interval exactly; before contact the velocity is the initial one
    assert np.allclose(df["time"], np.arange(len(df)) * 1e-7, rtol=1e-10, atol=0)  # %.10e
    assert df["vx1"].iloc[i0 - 1] == 5.0


@pytest.mark.yade
def test_head_on_sphere_wall_matches_analytic_hertz(tmp_path):
    doc = scenario(
        [sphere((0, 0, 0.01005), velocity=(0, 0, -2)), wall()],
        {"glass": GLASS, "steel": STEEL},
        duration=1.2e-4,
    )
    df, _ = run(tmp_path, "sw", doc)
    m = 4 / 3 * math.pi * R_GLASS**3 * GLASS["density"]
    ystar = laws.effective_young(GLASS["young"], GLASS["poisson"], STEEL["young"], STEEL["poisson"])
    # the facet is massless and fixed (m* = m) and hertzian=True gives R* = r (1 - 1e-8)
    ana = laws.hertz_impact(ystar, R_GLASS, m, 2.0)
    t_in, t_out, _, _ = contact_phase(df)
    assert df["overlap"].max() == pytest.approx(ana.max_overlap, rel=1e-4)
    assert df["normal_force"].max() == pytest.approx(ana.peak_force, rel=1e-4)
    assert t_out - t_in == pytest.approx(ana.contact_time, rel=1e-3)
    assert df["vz1"].iloc[-1] == pytest.approx(2.0, rel=1e-6)


# ------------------------------------------------------------------ restitution


@pytest.mark.yade
@pytest.mark.parametrize("geometry", ["sphere-sphere", "sphere-wall"])
def test_restitution_half_clipped(tmp_path, geometry):
    """e = 0.5, ``clip_normal_force: true``: the rebound ratio is 0.550, not 0.5.

    LIGGGHTS's damping (laws.hertz_normal_force, unclipped) gives exactly e; with
    the clipping to >= 0 (YADE's Mindlin, the callback adds nothing back) the ODE
    gives 0.55028 for any e = 0.5 impact, and YADE reproduces that ODE to 1e-4.
    """
    m = 4 / 3 * math.pi * R_GLASS**3 * GLASS["density"]
    if geometry == "sphere-sphere":
        doc = scenario(
            [
                sphere((-0.0101, 0, 0), velocity=(1, 0, 0)),
                sphere((0.0101, 0, 0), velocity=(-1, 0, 0)),
            ],
            {"glass": GLASS},
            e=0.5,
            duration=2e-4,
            every=10,
            clip=True,
        )
        df, _ = run(tmp_path, "ss", doc)
        ratio = -(df["vx1"].iloc[-1] - df["vx2"].iloc[-1]) / 2.0
        ystar = laws.effective_young(GLASS["young"], GLASS["poisson"])
        rstar, mstar, v = R_GLASS / 2, m / 2, 2.0
    else:
        doc = scenario(
            [sphere((0, 0, 0.01005), velocity=(0, 0, -1)), wall()],
            {"glass": GLASS, "steel": STEEL},
            e=0.5,
            duration=2e-4,
            every=10,
            clip=True,
        )
        df, _ = run(tmp_path, "sw", doc)
        ratio = df["vz1"].iloc[-1] / 1.0
        ystar = laws.effective_young(
            GLASS["young"], GLASS["poisson"], STEEL["young"], STEEL["poisson"]
        )
        rstar, mstar, v = R_GLASS, m, 1.0
    assert df["overlap"].iloc[-1] == 0.0
    clipped = impact(ystar, rstar, mstar, v, 0.5, clip=True)[3] / v
    unclipped = impact(ystar, rstar, mstar, v, 0.5, clip=False)[3] / v
    assert unclipped == pytest.approx(0.5, rel=1e-6)  # LIGGGHTS's model gives e exactly
    assert clipped == pytest.approx(0.5503, abs=1e-4)
    assert ratio == pytest.approx(clipped, rel=1e-3)  # measured: 2e-5 (ss), 3e-5 (sw)
    assert ratio == pytest.approx(0.5, rel=0.11)  # the clipping: +10.1 %
    # where YADE clips, LIGGGHTS's force would be attractive: YADE's stays >= 0
    assert df["normal_force"].min() >= 0.0


@pytest.mark.yade
@pytest.mark.parametrize("geometry", ["sphere-sphere", "sphere-wall"])
@pytest.mark.parametrize("e", [0.2, 0.5])
def test_unclipped_normal_force_gives_the_restitution(tmp_path, geometry, e):
    """Unclipped (the default) the callback restores LIGGGHTS's attractive tail: ratio = e.

    Measured at dt = tc/600: ratio/e - 1 = -1.1e-3 (e = 0.2), about -3e-4 (e = 0.5): the
    leapfrog's time-discretisation error (it shrinks with dt; LIGGGHTS's velocity Verlet
    steps the same sequence). The force turns attractive before separation, as in LIGGGHTS.
    """
    if geometry == "sphere-sphere":
        doc = scenario(
            [
                sphere((-0.0101, 0, 0), velocity=(1, 0, 0)),
                sphere((0.0101, 0, 0), velocity=(-1, 0, 0)),
            ],
            {"glass": GLASS},
            e=e,
            duration=2e-4,
            every=10,
            clip=False,
        )
    else:
        doc = scenario(
            [sphere((0, 0, 0.01005), velocity=(0, 0, -1)), wall()],
            {"glass": GLASS, "steel": STEEL},
            e=e,
            duration=2e-4,
            every=10,
            clip=False,
        )
    df = simulate(tmp_path, geometry, doc)
    if geometry == "sphere-sphere":
        ratio = -(df["vx1"].iloc[-1] - df["vx2"].iloc[-1]) / 2.0
    else:
        ratio = df["vz1"].iloc[-1]
    assert ratio == pytest.approx(e, rel=2e-3)
    assert df["normal_force"].min() < -0.02 * df["normal_force"].max()
    # YADE's own (clipped) part never goes below 0; the callback added the rest
    assert df["hertz_normal_force"].min() >= 0.0


# ------------------------------------------------------------------ cohesion at rest


def _pair_at_rest(law, k=3e6, overlap=1e-6):
    x = R_MP - overlap / 2
    return scenario(
        [sphere((-x, 0, 0), R_MP, "mp"), sphere((x, 0, 0), R_MP, "mp")],
        {"mp": MP},
        law=law,
        e=0.2,
        k=k,
        dt=1e-6,
        duration=2e-3,
        every=10,
    )


@pytest.mark.yade
@pytest.mark.parametrize("law", COHESIVE)
def test_cohesive_pair_settles_to_equilibrium_overlap(tmp_path, law):
    df, raw = run(tmp_path, law, _pair_at_rest(law))
    ystar = laws.effective_young(MP["young"], MP["poisson"])
    expected = laws.equilibrium_overlap(law, 3e6, ystar, R_MP, R_MP)
    last = df.iloc[-1]
    # measured: |relative error| < 1e-10 for all four laws after 2000 steps
    assert last["overlap"] == pytest.approx(expected, rel=1e-7)
    assert abs(last["normal_force"]) < 1e-7 * laws.cohesion_force(law, 3e6, expected, R_MP, R_MP)
    assert abs(last["vx1"]) < 1e-9 and abs(last["vx2"]) < 1e-9
    # the cohesion pulled them together: the overlap grew from 1 um
    assert expected > 5 * 1e-6
    # YADE's Hertz normal force balances the cohesion force of comparison.laws
    coh = laws.cohesion_force(law, 3e6, df["overlap"].to_numpy(), R_MP, R_MP)
    assert raw["hertz_normal"].iloc[-1] == pytest.approx(coh[-1], rel=1e-7)
    assert np.allclose(df["normal_force"], raw["hertz_normal"] - coh, rtol=0, atol=1e-9 * coh.max())


@pytest.mark.yade
@pytest.mark.parametrize("law", ["sjkr", "sjkr2"])
def test_wall_cohesion_settles_to_equilibrium_overlap(tmp_path, law):
    doc = scenario(
        [sphere((0, 0, R_MP - 1e-6), R_MP, "mp"), wall("steel")],
        {"mp": MP, "steel": STEEL},
        law=law,
        e=0.2,
        k=3e6,
        dt=1e-6,
        duration=2e-3,
        every=10,
    )
    ystar = laws.effective_young(MP["young"], MP["poisson"], STEEL["young"], STEEL["poisson"])
    expected = laws.equilibrium_overlap(law, 3e6, ystar, R_MP)
    df = simulate(tmp_path, law, doc, wall_cohesion=True)
    assert df["overlap"].iloc[-1] == pytest.approx(expected, rel=1e-7)
    # off by default: the sphere just sits there, with a Hertz force pushing it out
    df_off, _ = run(tmp_path, f"{law}-off", doc)
    assert df_off["overlap"].iloc[-1] == 0.0


# ------------------------------------------------------------------ friction caps


def _oblique(cap, e, law="sjkr2", k=3e6, mu=0.3):
    """Two MP spheres, 0.1 m/s head-on each, sliding past each other and spinning."""
    x = R_MP + 2e-6
    return scenario(
        [
            sphere((-x, 0, 0), R_MP, "mp", velocity=(0.1, 0.08, 0), spin=(0, 0, 150)),
            sphere((x, 0, 0), R_MP, "mp", velocity=(-0.1, -0.08, 0), spin=(0, 30, -50)),
        ],
        {"mp": MP},
        law=law,
        e=e,
        mu=mu,
        k=k,
        dt=2e-7,
        duration=2e-4,
        every=2,
        cap=cap,
    )


@pytest.mark.yade
@pytest.mark.parametrize("cap", ["hertz", "hertz_minus_cohesion"])
def test_oblique_impact_tangential_force_bounded_by_cap(tmp_path, cap):
    """e = 1 (no tangential damping): |Ft| <= cap in every row, and it reaches the cap."""
    df, raw = run(tmp_path, cap, _oblique(cap, 1.0))
    touching = df["overlap"].to_numpy() > 0.0
    assert touching.sum() > 100
    fcoh = laws.cohesion_force("sjkr2", 3e6, df["overlap"].to_numpy(), R_MP, R_MP)
    f_hm = df["normal_force"].to_numpy() + fcoh  # Hertz–Mindlin part (clipped, damped)
    bound = laws.coulomb_cap(0.3, f_hm, fcoh, cap)
    ft = df["tangential_force"].to_numpy()
    assert np.all(ft[touching] <= bound[touching] * (1 + 1e-9) + 1e-12)
    assert ft[touching].max() > 1e-3
    sliding = raw["sliding"].to_numpy().astype(bool) & touching
    assert sliding.sum() > 5
    assert np.allclose(ft[sliding], bound[sliding], rtol=1e-8)  # sliding: exactly at the cap
    sticking = touching & ~sliding
    assert sticking.sum() > 5  # it also sticks, below the cap


@pytest.mark.yade
def test_oblique_caps_differ_and_damping_exceeds_the_cap_when_sticking(tmp_path):
    """With damping (e = 0.5) the elastic part obeys the cap; sticking adds damping on top.

    That is LIGGGHTS's semantics too (Ft = elastic − gammat vt when |elastic| <= cap), so
    |Ft| may exceed the cap in a sticking row (seen at first touch: damping of the
    sliding velocity). Sliding rows sit exactly at the cap.
    """
    frames = {}
    for cap in ("hertz", "hertz_minus_cohesion"):
        df = simulate(tmp_path, cap, _oblique(cap, 0.5))
        touching = df["overlap"].to_numpy() > 0.0
        bound = laws.coulomb_cap(0.3, df["hertz_normal_force"], df["cohesion_force"], cap)
        se = df["shear_elastic"].to_numpy()
        assert np.all(se[touching] <= bound[touching] * (1 + 1e-9) + 1e-12)
        sliding = df["sliding"].to_numpy().astype(bool) & touching
        assert sliding.sum() > 5
        ft = df["tangential_force"].to_numpy()
        assert np.allclose(ft[sliding], bound[sliding], rtol=1e-8)
        # the recorded normal force is Hertz–Mindlin minus the law's cohesion
        assert np.allclose(
            df["normal_force"][touching],
            (df["hertz_normal_force"] - df["cohesion_force"])[touching],
            rtol=0,
            atol=1e-9 * df["hertz_normal_force"].max(),
        )
        frames[cap] = df
    # the cohesion inside the cap changes the tangential history
    a, b = (frames[c]["tangential_force"].to_numpy() for c in ("hertz", "hertz_minus_cohesion"))
    assert np.max(np.abs(a - b)) > 0.05 * max(a.max(), b.max())


def _spinning_onto_a_wall() -> dict:
    """A glass sphere spinning and sliding onto a steel wall (the wall scenarios' case)."""
    return scenario(
        [sphere((0, 0, 0.01005), velocity=(3, 0, -2), spin=(0, -200, 0)), wall()],
        {"glass": GLASS, "steel": STEEL},
        e=0.7,
        mu=0.3,
        duration=1.5e-4,
        every=2,
    )


@pytest.mark.yade
@pytest.mark.parametrize("geometry", ["sphere-sphere", "sphere-wall"])
def test_callback_cap_reproduces_yades_own_cap(tmp_path, geometry):
    """No cohesion: capping in the callback (mu |F_HM - 0|) equals YADE's own cap."""
    if geometry == "sphere-sphere":
        doc = scenario(
            [
                sphere((-0.01006, 0, 0), velocity=(3, 2, 0), spin=(0, 0, 150)),
                sphere((0.01006, 0, 0), velocity=(-3, -2, 0), spin=(0, 0, -50)),
            ],
            {"glass": GLASS},
            e=0.8,
            mu=0.3,
            every=2,
        )
        kw = {}
    else:  # YADE's own facets: the scenario's default wall is a study's LIGGGHTS mesh
        facets = {"yade_facets": True}
        doc = _spinning_onto_a_wall()
        # walls are capped in the callback only with wall cohesion
        kw = {"wall_cohesion": True, **facets}
    doc["friction_cap"] = "hertz"
    native = simulate(tmp_path, "native", doc, **({} if geometry == "sphere-sphere" else facets))
    doc["friction_cap"] = "hertz_minus_cohesion"
    capped = simulate(tmp_path, "callback", doc, callback_cap=True, **kw)
    assert capped["sliding"].sum() > 10
    cols = ["overlap", "normal_force", "tangential_force", "vx1", "vy1", "vz1", "wx1", "wy1", "wz1"]
    for c in cols:
        scale = max(native[c].abs().max(), 1e-30)
        assert np.max(np.abs(native[c] - capped[c])) <= 1e-9 * scale, c


@pytest.mark.yade
def test_the_wall_is_a_studys_mesh_wall_unless_yade_facets(tmp_path):
    """By default the wall meets the sphere as a study's walls do (``--surfaces mesh``): a
    LIGGGHTS mesh computed by the callback, no YADE body; ``yade_facets`` (the backend's
    check of YADE's own physics) gives YADE's two facets and YADE's own contact."""
    doc = _spinning_onto_a_wall()
    sc = load_scenario(write(tmp_path, "w", doc))
    mesh = yade_backend.simulate(sc, tmp_path / "mesh")
    facets = yade_backend.simulate(sc, tmp_path / "facets", yade_facets=True)
    assert (mesh.meta["yade"]["mesh_walls"], mesh.meta["yade"]["facets"]) == (1, 0)
    assert (facets.meta["yade"]["mesh_walls"], facets.meta["yade"]["facets"]) == (0, 2)
    assert mesh.meta["differences"] == []  # the run says which wall it had
    assert [d["term"] for d in facets.meta["differences"]] == ["the wall contact"]
    a, b = mesh.frame, facets.frame
    touching = a["overlap"] > 0
    assert touching.sum() > 100 and (a["n_contacts"][touching] == 1).all()
    peak = float(a["normal_force"].max())
    # the same normal force (R* = r against r (1 - 1e-8)), another tangential history
    assert np.max(np.abs(a["normal_force"] - b["normal_force"])) < 1e-6 * peak
    assert np.max(np.abs(a["tangential_force"] - b["tangential_force"])) > 0.1 * peak


# ------------------------------------------------------------------ pure parts of the backend


def test_render_resolves_the_cap_and_builds_the_wall(tmp_path):
    doc = scenario(
        [sphere((0.001, -0.002, 0.01005), velocity=(1, 0, -2)), wall()],
        {"glass": GLASS, "steel": STEEL},
        law="sjkr2",
        k=3e6,
        duration=1e-4,
        every=2,
    )
    sc = load_scenario(write(tmp_path, "w", doc))
    out = yade_backend.render(sc, wall_cohesion=True)
    assert out["scenario"]["friction_cap"] == "hertz_minus_cohesion"
    run_ = out["run"]
    assert (run_["every"], run_["rows"], run_["steps"]) == (2, 500, 1000)
    assert run_["wall_cohesion"] is True and run_["unclip_normal"] is False  # clipped
    assert run_["secant_shear"] is False and run_["yade_facets"] is False  # doc: secant off
    del doc["clip_normal_force"]  # the scenario defaults: unclipped, as LIGGGHTS 3.8,
    del doc["yade_secant_shear"]  # and LIGGGHTS's shear history, as a study's
    defaults = yade_backend.render(load_scenario(write(tmp_path, "default", doc)))
    assert defaults["run"]["unclip_normal"] is True and defaults["run"]["secant_shear"] is True
    v = np.asarray(run_["wall"]["vertices"])
    assert np.allclose(v[:, 2], 0.0)  # in the plane through `point` with `normal`
    # sphere 1's projection lies inside the first triangle, away from the diagonal
    a, b, c = (v[k, :2] for k in run_["wall"]["faces"][0])
    p = np.array([0.001, -0.002])
    m = np.column_stack([b - a, c - a])
    u, w = np.linalg.solve(m, p - a)
    assert u > 0.1 and w > 0.1 and u + w < 0.9
    doc["bodies"][0]["position"][2] = -0.01  # behind the wall
    with pytest.raises(SimulationFailed, match="wrong side of the wall"):
        yade_backend.render(load_scenario(write(tmp_path, "behind", doc)))


def test_contact_frame_conventions(tmp_path):
    """overlap, normal_force (on sphere 1, from body 2 towards it) and tangential_force."""
    doc = scenario(
        [sphere((-0.0101, 0, 0)), sphere((0.0101, 0, 0))], {"glass": GLASS}, duration=2e-7, every=1
    )
    sc = load_scenario(write(tmp_path, "f", doc))
    cols = {"step": [0, 1, 2]}
    for k, x in ((1, [-0.0101, -0.0099, -0.0098]), (2, [0.0101, 0.0099, 0.0098])):
        for c in yade_contact_body_columns():
            cols[f"{c}{k}"] = [0.0, 0.0, 0.0]
        cols[f"x{k}"] = x
    cols["fx1"] = [0.0, -7.0, -9.0]  # pushed back towards -x: repulsive
    cols["fy1"] = [0.0, 3.0, 0.0]
    for c in yade_backend.DIAGNOSTICS:
        cols[c] = [0, 0, 0] if c in ("n_contacts", "sliding") else [0.0, 0.0, 0.0]
    cols["hertz_normal"] = [0.0, 7.0, 9.0]
    frame = yade_backend.contact_frame(pd.DataFrame(cols), sc)
    assert np.allclose(frame["time"], [0.0, 1e-7, 2e-7])
    assert np.allclose(frame["overlap"], [0.0, 0.0002, 0.0004])
    assert np.allclose(frame["normal_force"], [0.0, 7.0, 9.0])
    assert np.allclose(frame["tangential_force"], [0.0, 3.0, 0.0])
    with pytest.raises(ReadError, match="expected steps"):
        yade_backend.contact_frame(pd.DataFrame(cols).iloc[:2], sc)


def yade_contact_body_columns():
    return ("x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz", "fx", "fy", "fz", "tx", "ty", "tz")


# ------------------------------------------------------------------ failures


@pytest.mark.yade
def test_broken_script_raises_simulation_failed(tmp_path, monkeypatch):
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('deliberately broken script')\n")
    monkeypatch.setattr(yade_backend, "SCRIPT", broken)
    doc = _pair_at_rest("sjkr2")
    with pytest.raises(SimulationFailed) as err:
        run_contact(write(tmp_path, "broken", doc), "yade", tmp_path / "out")
    assert "deliberately broken script" in err.value.reason
    assert err.value.log and Path(err.value.log).is_file()


@pytest.mark.yade
def test_non_finite_history_raises_simulation_failed(tmp_path):
    """Two spheres on the same centre: YADE's contact normal is 0/0, the history NaN."""
    doc = _pair_at_rest("sjkr2")
    doc["bodies"][1]["position"] = list(doc["bodies"][0]["position"])
    with pytest.raises(SimulationFailed, match="non-finite value in the YADE history") as err:
        run_contact(write(tmp_path, "nan", doc), "yade", tmp_path / "out")
    assert "step 0" in err.value.reason


# ------------------------------------------------------------------ several in one process

#: A contact script whose scenario exits the process (status 9) when its workdir's path
#: holds "crash": a YADE crash in the middle of a batch.
CRASHING_SCRIPT = '''
import os, sys
from comparison.yade import contact_scene

_run = contact_scene.run_scenario


def run_scenario(scenario, workdir):
    if "crash" in str(workdir):
        os._exit(9)
    _run(scenario, workdir)


contact_scene.run_scenario = run_scenario
contact_scene.main(sys.argv)
'''


@pytest.mark.yade
def test_several_scenarios_run_in_one_process_each_as_if_alone(tmp_path, monkeypatch):
    """``run_contacts`` (``cohesion-study contact A B ...``) runs YADE's scenarios in one
    process. A scenario that fails there (a NaN history) is recorded in its own log and
    the next one runs from a reset scene; one that crashes the process runs again alone
    (and fails with the crash's status); the ones not reached run in a new batch. A
    scenario gives the same contact.csv, byte for byte, in a batch after a failure as
    run alone."""
    script = tmp_path / "contact.py"
    script.write_text(CRASHING_SCRIPT)
    monkeypatch.setattr(yade_backend, "SCRIPT", script)
    nan = _pair_at_rest("sjkr2")
    nan["bodies"][1]["position"] = list(nan["bodies"][0]["position"])
    ok = write(tmp_path, "ok", _pair_at_rest("linear"))
    items = [(write(tmp_path, "nan", nan), tmp_path / "nan"), (ok, tmp_path / "ok"),
             (ok, tmp_path / "crash"), (ok, tmp_path / "unreached")]
    got = run_contacts(items, "yade")
    nan_err, ok_csv, crash_err, unreached_csv = got
    assert isinstance(nan_err, SimulationFailed)
    assert "non-finite value in the YADE history" in nan_err.reason
    own_log = tmp_path / "nan" / "work-yade" / yade_backend.LOG
    assert nan_err.log == str(own_log) and "Traceback" in own_log.read_text()
    assert isinstance(crash_err, SimulationFailed) and "status 9" in crash_err.reason
    assert ok_csv.read_bytes() == unreached_csv.read_bytes()
    batch = json.loads((tmp_path / "ok" / "meta.json").read_text())
    alone = json.loads((tmp_path / "unreached" / "meta.json").read_text())
    assert batch["yade"]["batch"]["scenarios"] == 4 and "batch" not in alone["yade"]
    assert 0 < batch["wall_time"] < batch["yade"]["batch"]["wall_time"]
    # the process's own output is apart from the scenarios' logs
    process_log = tmp_path / "nan" / "work-yade" / yade_backend.BATCH_LOG
    assert "Welcome to Yade" in process_log.read_text()
    assert "Welcome to Yade" not in (tmp_path / "ok" / "work-yade" / yade_backend.LOG).read_text()
