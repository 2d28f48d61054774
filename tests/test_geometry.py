"""Tests of comparison.inputs.geometry: pure mesh tests and real YADE / LIGGGHTS import runs."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
import trimesh

from comparison.inputs import geometry as g
from comparison.simulators import run_liggghts, run_yade

R = 0.011  # study die radius (m)
#: chordal tolerance (m) -> sides of the inscribed polygon for R = 11 mm
EXPECTED_SEGMENTS = {1e-6: 233, 1e-5: 74, 1e-4: 24, 1e-3: 8}


def study(tolerance: float = 1e-5, **kw) -> g.DieGeometry:
    params = dict(
        die_diameter=0.022,
        die_height=0.030,
        punch_diameter=0.022,
        lower_punch_z=0.0,
        upper_punch_z=0.025,
        tolerance=tolerance,
    )
    params.update(kw)
    return g.DieGeometry(**params)


def ring_xy(mesh: trimesh.Trimesh, z: float) -> np.ndarray:
    """xy of the vertices of ``mesh`` at height ``z``, excluding the axis."""
    v = mesh.vertices[mesh.vertices[:, 2] == z]
    v = v[np.hypot(v[:, 0], v[:, 1]) > 0]
    return v[np.lexsort((v[:, 1], v[:, 0]))][:, :2]


# --------------------------------------------------------------------------- segments


@pytest.mark.parametrize(("tol", "n"), sorted(EXPECTED_SEGMENTS.items()))
def test_segments_for_study_tolerances(tol, n):
    assert g.segments_for_tolerance(R, tol) == n


@pytest.mark.parametrize("tol", sorted(EXPECTED_SEGMENTS))
def test_segments_minimal(tol):
    n = g.segments_for_tolerance(R, tol)
    assert R * (1 - math.cos(math.pi / n)) <= tol
    assert R * (1 - math.cos(math.pi / (n - 1))) > tol


def test_segments_minimal_over_a_range():
    rng = np.random.default_rng(1)
    for _ in range(300):
        radius = float(10 ** rng.uniform(-4, 0))
        tol = radius * float(10 ** rng.uniform(-7, -0.5))
        n = g.segments_for_tolerance(radius, tol)
        assert n >= 3
        assert g.sagitta(radius, n) <= tol * (1 + 1e-12)
        if n > 3:
            assert g.sagitta(radius, n - 1) > tol


@pytest.mark.parametrize("n", [3, 4, 5, 6, 8, 24, 74, 100, 233, 1000, 4096])
def test_segments_exact_boundary(n):
    # a tolerance equal to the sagitta of n sides (either formula) gives n, not n + 1
    assert g.segments_for_tolerance(R, R * (1 - math.cos(math.pi / n))) == n
    assert g.segments_for_tolerance(R, g.sagitta(R, n)) == n
    assert g.segments_for_tolerance(1.0, 1.0 - math.cos(math.pi / n)) == n
    # a hair below it needs more sides
    assert g.segments_for_tolerance(R, g.sagitta(R, n) * (1 - 1e-9)) == n + 1


def test_segments_min_segments_and_coarse_tolerance():
    assert g.segments_for_tolerance(R, 10 * R) == 3
    assert g.segments_for_tolerance(R, R) == 3
    assert g.segments_for_tolerance(R, 1e-3, min_segments=12) == 12
    assert g.segments_for_tolerance(R, 1e-6, min_segments=12) == 233
    # very fine tolerances do not break the closed form
    assert g.segments_for_tolerance(1.0, 1e-15) > 1e7


@pytest.mark.parametrize(
    ("radius", "tol", "min_segments"),
    [
        (0.0, 1e-5, 3),
        (-0.011, 1e-5, 3),
        (0.011, 0.0, 3),
        (0.011, -1e-5, 3),
        (math.nan, 1e-5, 3),
        (0.011, math.inf, 3),
        (0.011, 1e-5, 2),
    ],
)
def test_segments_invalid(radius, tol, min_segments):
    with pytest.raises(ValueError):
        g.segments_for_tolerance(radius, tol, min_segments)


# --------------------------------------------------------------------------- geometry


def test_geometry_validation():
    study()  # valid
    bad = [
        dict(die_diameter=0.0),
        dict(die_diameter=-0.022),
        dict(die_height=0.0),
        dict(punch_diameter=0.0),
        dict(punch_diameter=0.023),  # does not fit into the die
        dict(upper_punch_z=0.0),  # not above the lower punch
        dict(upper_punch_z=-0.01),
        dict(tolerance=0.0),
        dict(tolerance=-1e-5),
        dict(tolerance=0.02),  # mm mistaken for m
        dict(axial_divisions=0),
        dict(axial_divisions=1.5),
        dict(axial_divisions=True),
        dict(die_height=math.nan),
        dict(lower_punch_z=math.inf),
        dict(die_diameter="0.022"),
    ]
    for kw in bad:
        with pytest.raises(ValueError):
            study(**kw)


def test_geometry_is_frozen():
    geom = study()
    with pytest.raises(dataclasses.FrozenInstanceError):
        geom.tolerance = 1e-3  # type: ignore[misc]


@pytest.mark.parametrize("tol", sorted(EXPECTED_SEGMENTS))
def test_facet_counts(tol):
    n = EXPECTED_SEGMENTS[tol]
    counts = g.facet_counts(g.die_meshes(study(tol)))
    assert counts == {"matrix": 2 * n, "lower_punch": n, "upper_punch": n}


def test_facet_counts_fall_as_tolerance_grows():
    totals = [
        sum(g.facet_counts(g.die_meshes(study(t))).values()) for t in sorted(EXPECTED_SEGMENTS)
    ]
    assert totals == sorted(totals, reverse=True)
    assert len(set(totals)) == len(totals)


@pytest.mark.parametrize("tol", sorted(EXPECTED_SEGMENTS))
@pytest.mark.parametrize("axial", [1, 4])
def test_mesh_structure(tol, axial):
    geom = study(tol, axial_divisions=axial)
    n = EXPECTED_SEGMENTS[tol]
    meshes = g.die_meshes(geom)
    assert list(meshes) == ["matrix", "lower_punch", "upper_punch"]
    for name, mesh in meshes.items():
        # merged vertices, no degenerate faces, consistent winding
        assert len(np.unique(mesh.vertices, axis=0)) == len(mesh.vertices), name
        assert np.all(mesh.area_faces > 0), name
        assert mesh.is_winding_consistent, name
        assert not mesh.is_watertight  # open tube and discs
    tube = meshes["matrix"]
    assert len(tube.vertices) == n * (axial + 1)
    # each vertex on the die circle
    np.testing.assert_allclose(np.hypot(tube.vertices[:, 0], tube.vertices[:, 1]), R, rtol=1e-13)
    # an open tube: two boundary loops of n edges
    edges = tube.edges_sorted
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 1).sum() == 2 * n
    assert set(counts) <= {1, 2}
    for disc in (meshes["lower_punch"], meshes["upper_punch"]):
        assert len(disc.vertices) == n + 1
        _, counts = np.unique(disc.edges_sorted, axis=0, return_counts=True)
        assert (counts == 1).sum() == n


def test_bounds():
    geom = study(1e-5, axial_divisions=3)
    meshes = g.die_meshes(geom)
    assert meshes["matrix"].bounds[0][2] == 0.0
    assert meshes["matrix"].bounds[1][2] == 0.030
    assert meshes["matrix"].bounds[1][0] == R  # vertex 0 on +x
    assert np.all(meshes["lower_punch"].vertices[:, 2] == 0.0)
    assert np.all(meshes["upper_punch"].vertices[:, 2] == 0.025)
    shifted = g.die_meshes(study(1e-5, lower_punch_z=0.002, upper_punch_z=0.02))
    assert shifted["matrix"].bounds[0][2] == 0.002
    assert shifted["matrix"].bounds[1][2] == pytest.approx(0.032, abs=1e-15)
    assert np.all(shifted["lower_punch"].vertices[:, 2] == 0.002)


@pytest.mark.parametrize("tol", sorted(EXPECTED_SEGMENTS))
def test_punch_rims_coincide_with_die_vertices(tol):
    geom = study(tol, axial_divisions=5, upper_punch_z=0.024)  # 0.024 is a ring height
    m = g.die_meshes(geom)
    bottom = ring_xy(m["matrix"], 0.0)
    np.testing.assert_array_equal(ring_xy(m["lower_punch"], 0.0), bottom)
    np.testing.assert_array_equal(ring_xy(m["upper_punch"], 0.024), bottom)
    np.testing.assert_array_equal(ring_xy(m["matrix"], 0.024), bottom)
    # the punch discs exactly cover the die polygon: same area as the cross-section
    assert m["lower_punch"].area == pytest.approx(g.cross_section_area(geom), rel=1e-14)


def test_smaller_punch_uses_its_own_segments():
    geom = study(1e-5, punch_diameter=0.020)
    m = g.die_meshes(geom)
    n_punch = g.segments_for_tolerance(0.010, 1e-5)
    assert n_punch != 74
    assert g.facet_counts(m) == {"matrix": 148, "lower_punch": n_punch, "upper_punch": n_punch}
    rim = m["lower_punch"].vertices[1:]
    np.testing.assert_allclose(np.hypot(rim[:, 0], rim[:, 1]), 0.010, rtol=1e-13)
    assert rim[0].tolist() == [0.010, 0.0, 0.0]  # same phase as the die


def test_normals():
    m = g.die_meshes(study(1e-4, axial_divisions=2))
    tube = m["matrix"]
    centres = tube.triangles_center
    radial = centres[:, :2] / np.hypot(centres[:, 0], centres[:, 1])[:, None]
    np.testing.assert_allclose(tube.face_normals[:, 2], 0.0, atol=1e-12)
    # inward: anti-parallel to the radial direction of the facet centre
    assert np.all(np.einsum("ij,ij->i", tube.face_normals[:, :2], radial) < -0.98)
    np.testing.assert_allclose(m["lower_punch"].face_normals, [[0, 0, 1]] * 24, atol=1e-15)
    np.testing.assert_allclose(m["upper_punch"].face_normals, [[0, 0, -1]] * 24, atol=1e-15)


def test_axial_divisions_multiply_facets_keep_surface():
    base = g.die_meshes(study(1e-5))
    for axial in (2, 7, 15):
        m = g.die_meshes(study(1e-5, axial_divisions=axial))
        assert len(m["matrix"].faces) == axial * len(base["matrix"].faces)
        assert m["matrix"].area == pytest.approx(base["matrix"].area, rel=1e-12)
        np.testing.assert_allclose(m["matrix"].bounds, base["matrix"].bounds, atol=1e-15)
        # all vertices are on the same polygon, the rims are unchanged
        np.testing.assert_array_equal(ring_xy(m["matrix"], 0.0), ring_xy(base["matrix"], 0.0))
        np.testing.assert_array_equal(ring_xy(m["matrix"], 0.03), ring_xy(base["matrix"], 0.03))
        heights = np.unique(m["matrix"].vertices[:, 2])
        assert len(heights) == axial + 1
        # each facet is at most one ring tall
        extent = np.ptp(m["matrix"].triangles[:, :, 2], axis=1)
        np.testing.assert_allclose(extent, 0.03 / axial, rtol=1e-12)
        # the punches do not depend on the axial divisions
        for name in ("lower_punch", "upper_punch"):
            np.testing.assert_array_equal(m[name].vertices, base[name].vertices)
            np.testing.assert_array_equal(m[name].faces, base[name].faces)


def test_cross_section_and_volume():
    for tol, n in EXPECTED_SEGMENTS.items():
        geom = study(tol)
        area = g.cross_section_area(geom)
        assert area == pytest.approx(0.5 * n * R**2 * math.sin(2 * math.pi / n), rel=1e-14)
        assert area < math.pi * R**2
        # matches the triangulated punch face
        assert area == pytest.approx(g.die_meshes(geom)["lower_punch"].area, rel=1e-13)
        assert g.cavity_volume(geom) == pytest.approx(area * 0.025, rel=1e-14)
        assert g.cavity_volume(geom, 0.008) == pytest.approx(area * 0.008, rel=1e-14)
    # the polygon falls short of the circle by ~(2 pi / n)^2 / 6 (1.2e-4 at 233 sides)
    deficit = 1 - g.cross_section_area(study(1e-6)) / (math.pi * R**2)
    assert deficit == pytest.approx((2 * math.pi / 233) ** 2 / 6, rel=1e-3)
    with pytest.raises(ValueError):
        g.cavity_volume(study(), -0.001)


def test_min_angle_within_liggghts_limits_for_study_tolerances():
    for tol in EXPECTED_SEGMENTS:
        for name, mesh in g.die_meshes(study(tol)).items():
            assert g.min_angle_degrees(mesh) > g.LIGGGHTS_SOFT_MIN_ANGLE_DEG, (tol, name)
    # a finer mesh needs axial divisions to keep the wall facets acceptable
    fine = study(1e-7)
    assert g.min_angle_degrees(g.die_meshes(fine)["matrix"]) < g.LIGGGHTS_DEFAULT_CURVATURE_DEG
    fine10 = study(1e-7, axial_divisions=10)
    assert g.min_angle_degrees(g.die_meshes(fine10)["matrix"]) > g.LIGGGHTS_SOFT_MIN_ANGLE_DEG


# --------------------------------------------------------------------------- STL files


def test_write_stl_deterministic_and_atomic(tmp_path):
    geom = study(1e-5, axial_divisions=3)
    a = g.write_die_stls(geom, tmp_path / "a")
    b = g.write_die_stls(study(1e-5, axial_divisions=3), tmp_path / "b")
    assert set(a) == {"matrix", "lower_punch", "upper_punch"}
    for name in a:
        assert a[name].name == f"{name}.stl"
        assert a[name].read_bytes() == b[name].read_bytes()
    # rewriting replaces the file in place, leaves no temporary files behind
    before = a["matrix"].read_bytes()
    g.write_die_stls(geom, tmp_path / "a")
    assert a["matrix"].read_bytes() == before
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(
        ["matrix.stl", "lower_punch.stl", "upper_punch.stl"]
    )


def test_write_stl_ascii_format(tmp_path):
    mesh = g.die_meshes(study(1e-3))["lower_punch"]
    path = tmp_path / "disc.stl"
    g.write_stl(mesh, path)
    text = path.read_text(encoding="ascii")
    lines = text.splitlines()
    assert lines[0] == "solid lower_punch"
    assert lines[-1] == "endsolid lower_punch"
    assert text.endswith("\n")
    assert text.count("facet normal") == 8
    assert text.count("endfacet") == 8
    assert lines[1].split() == ["facet", "normal", "0", "0", "1"]
    assert lines[3].split() == ["vertex", "0", "0", "0"]
    assert lines[4].split() == ["vertex", "0.011", "0", "0"]
    assert "e-1" not in text  # no round-off noise like 6.7e-19
    assert "-0 " not in text and not re.search(r"-0$", text, re.M)


@pytest.mark.parametrize("tol", [1e-6, 1e-3])
def test_stl_round_trip(tmp_path, tol):
    for name, mesh in g.die_meshes(study(tol, axial_divisions=2)).items():
        path = tmp_path / f"{name}.stl"
        g.write_stl(mesh, path)
        back = trimesh.load_mesh(path, file_type="stl", process=False)
        assert len(back.faces) == len(mesh.faces)
        np.testing.assert_allclose(back.triangles, mesh.triangles, rtol=0, atol=1e-15)
        # the normals written in the file agree with the winding
        normals = np.array(
            [
                list(map(float, ln.split()[2:]))
                for ln in path.read_text().splitlines()
                if "normal" in ln
            ]
        )
        np.testing.assert_allclose(normals, mesh.face_normals, atol=1e-12)


# --------------------------------------------------------------------------- YADE

YADE_PROBE = r"""
import json
import sys

from yade import utils, ymport
from yade.wrapper import *  # noqa: F403

out = {}
mat = O.materials.append(FrictMat(young=2.5e8, poisson=0.25, frictionAngle=0.5, density=3500))
facet_ids = {}
for name in sys.argv[1:]:
    ids = O.bodies.append(ymport.stl(name + ".stl", fixed=True, material=mat))
    facet_ids[name] = set(ids)
    lo = [float("inf")] * 3
    hi = [-float("inf")] * 3
    for i in ids:
        b = O.bodies[i]
        for v in b.shape.vertices:
            p = b.state.pos + b.state.ori * v
            for k in range(3):
                lo[k] = min(lo[k], p[k])
                hi[k] = max(hi[k], p[k])
    out[name] = {
        "facets": len(ids),
        "lo": lo,
        "hi": hi,
        "area": sum(O.bodies[i].shape.area for i in ids),
        "normals": [list(O.bodies[i].shape.normal) for i in ids],
    }

r = 1.05e-3
s = O.bodies.append(utils.sphere((0.003, 0.002, r), r, material=mat))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()]),
    InteractionLoop(
        [Ig2_Facet_Sphere_ScGeom(hertzian=True)],
        [Ip2_FrictMat_FrictMat_MindlinPhys()],
        [Law2_ScGeom_MindlinPhys_Mindlin()],
    ),
    NewtonIntegrator(gravity=(0, 0, -9.81), damping=0.2),
]
O.dt = 2e-6
O.run(600, True)
partners = [i.id1 if i.id2 == s else i.id2 for i in O.interactions.withBody(s) if i.isReal]
out["sphere"] = {
    "z": O.bodies[s].state.pos[2],
    "partners": {n: sum(p in ids for p in partners) for n, ids in facet_ids.items()},
}
print("GEOMETRY_JSON " + json.dumps(out))
"""


@pytest.mark.yade
@pytest.mark.parametrize(("tol", "axial"), [(1e-5, 3), (1e-6, 1)])
def test_yade_imports_stls(tmp_path, tol, axial):
    geom = study(tol, axial_divisions=axial)
    meshes = g.die_meshes(geom)
    g.write_die_stls(geom, tmp_path)
    script = tmp_path / "probe.py"
    script.write_text(YADE_PROBE)
    log = tmp_path / "yade.log"
    outcome = run_yade(script, list(meshes), tmp_path, log=log, timeout=300)
    text = log.read_text(errors="replace")
    assert outcome.returncode == 0, text[-3000:]
    line = next(ln for ln in text.splitlines() if ln.startswith("GEOMETRY_JSON "))
    res = json.loads(line.split(" ", 1)[1])

    counts = g.facet_counts(meshes)
    for name, mesh in meshes.items():
        assert res[name]["facets"] == counts[name], name
        # YADE parses STL coordinates as 32-bit floats: ~1e-9 m at these sizes
        np.testing.assert_allclose(res[name]["lo"], mesh.bounds[0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(res[name]["hi"], mesh.bounds[1], rtol=0, atol=1e-9)
        assert res[name]["area"] == pytest.approx(mesh.area, rel=1e-6)
        # YADE's facet normals follow the winding of the file (float32 vertices: the
        # normal of a 0.3 mm wide facet is off by up to ~3e-6)
        dots = np.einsum("ij,ij->i", np.array(res[name]["normals"]), mesh.face_normals)
        assert np.all(dots > 1 - 1e-8), (name, dots.min())
    assert res["matrix"]["lo"][2] == pytest.approx(geom.lower_punch_z, abs=1e-9)
    assert res["matrix"]["hi"][2] == pytest.approx(geom.die_top_z, abs=1e-9)
    assert res["lower_punch"]["hi"][2] == pytest.approx(geom.lower_punch_z, abs=1e-9)
    assert res["upper_punch"]["lo"][2] == pytest.approx(geom.upper_punch_z, abs=1e-9)
    assert res["matrix"]["hi"][0] == pytest.approx(geom.die_radius, abs=1e-9)

    # the sphere rests on the lower punch: in contact with it, not fallen through
    sphere = res["sphere"]
    assert sphere["z"] > 0.0
    # (free fall over the 600 steps of 2e-6 s would have lowered it by 7 um)
    assert sphere["z"] == pytest.approx(1.05e-3, abs=1e-6)
    assert sphere["partners"]["lower_punch"] >= 1
    assert sphere["partners"]["matrix"] == 0


# --------------------------------------------------------------------------- LIGGGHTS

#: the line LIGGGHTS 3.8.0 prints for each mesh when the first run is set up
LIGGGHTS_IMPORT_RE = re.compile(
    r"^Import and parallelization of mesh (\S+) containing (\d+) triangle\(s\) successful$",
    re.M,
)

LIGGGHTS_DECK = """\
atom_style granular
atom_modify map array
communicate single vel yes
boundary f f f
newton off
units si
region box block -0.012 0.012 -0.012 0.012 -0.002 {ztop} units box
create_box 2 box
neighbor 0.0005 bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype 2.5e8 2.5e8
fix m2 all property/global poissonsRatio peratomtype 0.25 0.25
fix m3 all property/global coefficientRestitution peratomtypepair 2 0.5 0.5 0.5 0.5
fix m4 all property/global coefficientFriction peratomtypepair 2 0.5 0.5 0.5 0.5
pair_style gran model hertz tangential history
pair_coeff * *
timestep 1e-6
fix gravi all gravity 9.81 vector 0 0 -1
fix matrix all mesh/surface file matrix.stl type 2
fix lower_punch all mesh/surface file lower_punch.stl type 2
fix upper_punch all mesh/surface file upper_punch.stl type 2
fix walls all wall/gran model hertz tangential history &
    mesh n_meshes 3 meshes matrix lower_punch upper_punch
create_atoms 1 single 0.003 0.002 0.00105 units box
create_atoms 1 single 0.0 0.0 0.012 units box
set group all diameter 0.0021 density 3500
fix integr all nve/sphere
variable z1 equal z[1]
variable z2 equal z[2]
thermo_style custom step atoms ke v_z1 v_z2
thermo 500
run 2000
print "PROBE z1 ${{z1}} z2 ${{z2}}"
"""


@pytest.mark.liggghts
@pytest.mark.parametrize(("tol", "axial"), [(1e-6, 1), (1e-5, 1), (1e-4, 1), (1e-3, 1), (1e-5, 10)])
def test_liggghts_imports_stls(tmp_path, tol, axial):
    geom = study(tol, axial_divisions=axial)
    meshes = g.die_meshes(geom)
    g.write_die_stls(geom, tmp_path)
    deck = tmp_path / "in.deck"
    deck.write_text(LIGGGHTS_DECK.format(ztop=geom.die_top_z + 0.002))
    log = tmp_path / "screen.log"
    outcome = run_liggghts(deck, tmp_path, log=log, timeout=300)
    text = log.read_text(errors="replace")
    assert outcome.returncode == 0, text[-3000:]
    imported = {name: int(n) for name, n in LIGGGHTS_IMPORT_RE.findall(text)}
    assert imported == g.facet_counts(meshes), text[-3000:]
    # no mesh quality complaints (aspect ratio, curvature, duplicates) for these meshes
    assert "aspect ratio" not in text
    assert "WARNING" not in text.replace("WARNING: Using unoptimized", "")
    probe = re.search(r"^PROBE z1 (\S+) z2 (\S+)$", text, re.M)
    assert probe, text[-3000:]
    z1, z2 = float(probe.group(1)), float(probe.group(2))
    # the first particle rests on the lower punch (Hertz overlap under its weight ~1e-7 m)
    assert z1 > 0.0
    assert z1 == pytest.approx(1.05e-3, abs=1e-6)
    # the second one falls freely meanwhile: 2000 steps of 1e-6 s -> g t^2 / 2 = 19.6 um
    assert 0.012 - z2 == pytest.approx(0.5 * 9.81 * 2e-3**2, rel=0.05)
