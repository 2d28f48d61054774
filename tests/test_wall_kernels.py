"""The compiled mesh-wall kernels (``comparison.yade.wall_kernels``) against the numpy code.

``MeshWall`` and ``MeshGroup`` run their per-step work either in numpy
(``method="numpy"``, the reference: ``comparison.yade.mesh.find_contacts`` and
``comparison.yade.walls.contact_forces``) or in the kernels (``method="kernels"``). Both
are stepped side by side through the same configurations: random die beds (the matrix
and both punches, the upper punch moving, polydisperse spheres, contacts created and
released, candidate rebuilds), with cohesion on and off and clipping on and off, and
hand-built face, edge and corner contacts, spheres sliding across coplanar neighbours
(one shared history) and over the punch's fan. Every force, torque, history, reaction
and radial force agrees to 1e-12 relative (on numpy 1.24 and 2.4 they are equal bit for
bit), the discrete results (contacts, history keys, counts, rebuilds) exactly. The
numpy path is checked not to call a kernel and the kernels path not to call the numpy
code, so the comparison cannot be vacuous; the kernels' plain-Python versions
(``.py_func``, the fallback without numba) agree with the compiled ones.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from dataclasses import dataclass, replace

import numpy as np
import pytest

from comparison.inputs import geometry
from comparison.yade import mesh as ym
from comparison.yade import wall_kernels as wk
from comparison.yade import walls as yw

R = 1.05e-3
DIE = 0.022
H_UPPER = 0.012  # upper punch face at the start
DT = 1e-5
needs_numba = pytest.mark.skipif(not wk.NUMBA, reason="numba is not importable")

PLAIN = yw.WallMaterial(2.0e8, 0.25, 0.3, 0.2)
COHESIVE = {  # name: (law, cap, k on particle–wall contacts)
    "sjkr": ("sjkr", "hertz_minus_cohesion", 2e6),
    "sjkr2_clip": ("sjkr2", "hertz", 3e6),
    "linear": ("linear", "hertz", 2e6),
    "paper": ("sjkr2_paper", "hertz_minus_cohesion", 4e6),
    "none_law_k": ("none", "hertz_minus_cohesion", 1e6),
}
MATERIALS = {
    "plain": PLAIN,
    "clip": replace(PLAIN, clip=True),
    "slippery": replace(PLAIN, friction=0.02),
    **{name: replace(PLAIN, law=law, cap=cap, cohesion_energy_density=k,
                     clip=name.endswith("clip"), friction=0.05 if name == "paper" else 0.3)
       for name, (law, cap, k) in COHESIVE.items()},
}  # fmt: skip


def die_triangles(tolerance: float = 1e-4) -> dict[str, np.ndarray]:
    geom = geometry.DieGeometry(DIE, 0.030, DIE, 0.0, H_UPPER, tolerance)
    return {n: m.vertices[m.faces] for n, m in geometry.die_meshes(geom).items()}


@dataclass
class Bed:
    """Spheres and their per-sphere constants (arrays as the callback passes them)."""

    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    young: np.ndarray
    poisson: np.ndarray


def random_bed(n: int, seed: int) -> Bed:
    """Spheres in the die: a third pressed against (or just off) the wall, a third on each
    punch, moving so that contacts start and end over a few steps."""
    rng = np.random.default_rng(seed)
    radius = R * rng.uniform(0.8, 1.2, n)
    gap = rng.uniform(-0.08, 0.04, n) * radius  # < 0: overlapping a wall
    phi = rng.uniform(0.0, 2 * math.pi, n)
    rho = rng.uniform(0.0, DIE / 2 - 1.3 * R, n)
    z = rng.uniform(2 * R, H_UPPER - 2 * R, n)
    part = np.arange(n) % 3
    rho = np.where(part == 0, DIE / 2 - radius - gap, rho)
    z = np.where(part == 1, radius + gap, z)
    z = np.where(part == 2, H_UPPER - radius - gap, z)
    x = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])
    v = rng.normal(scale=0.3, size=(n, 3))
    w = rng.normal(scale=200.0, size=(n, 3))
    mass = 3500.0 * 4.0 / 3.0 * math.pi * radius**3
    young = rng.uniform(2.0e8, 3.0e8, n)
    poisson = rng.uniform(0.2, 0.3, n)
    return Bed(x, v, w, radius, mass, young, poisson)


def make_walls(tri: dict[str, np.ndarray], mat: yw.WallMaterial, method: str) -> list:
    return [yw.MeshWall(n, ym.topology(t), mat, skin=0.25 * R, method=method)
            for n, t in tri.items()]  # fmt: skip


def step_all(walls: list, group: yw.MeshGroup | None, bed: Bed, step: int) -> dict:
    """One step: the upper punch moved, every wall's (or the group's) contacts and forces."""
    for m in walls:
        if m.name == "upper_punch":
            m.offset = np.array([0.0, 0.0, -2e-6 * step])
            m.velocity = np.array([0.0, 0.0, -0.2])
    out: dict = {}
    units = [(None, group)] if group is not None else [(m.name, m) for m in walls]
    for name, unit in units:
        c = unit.contacts(bed.x, bed.radius)
        f, tq = unit.forces(c, bed.v, bed.w[c.sphere], bed.radius, bed.mass, bed.young,
                            bed.poisson, DT)  # fmt: skip
        hist = (unit._hist_key, unit._hist_shear)
        out[name] = (c, f, tq, hist)
    out["walls"] = [(m.force, m.radial_force, m.n_contacts, m.rebuilds) for m in walls]
    return out


def assert_close(a: np.ndarray, b: np.ndarray, what: str) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, what
    if a.size:
        scale = max(np.abs(a).max(), np.abs(b).max())
        assert np.abs(a - b).max() <= 1e-12 * scale, (what, np.abs(a - b).max(), scale)


def assert_same_step(ref: dict, got: dict) -> None:
    assert ref.keys() == got.keys()
    for name in ref:
        if name == "walls":
            continue
        (c1, f1, t1, h1), (c2, f2, t2, h2) = ref[name], got[name]
        np.testing.assert_array_equal(c1.sphere, c2.sphere)
        np.testing.assert_array_equal(c1.triangle, c2.triangle)
        for attr in ("point", "normal", "overlap"):
            assert_close(getattr(c1, attr), getattr(c2, attr), f"{name} {attr}")
        assert_close(f1, f2, f"{name} force")
        assert_close(t1, t2, f"{name} torque")
        np.testing.assert_array_equal(h1[0], h2[0])
        assert_close(h1[1], h2[1], f"{name} shear history")
    scale = max(1e-300, *(float(np.abs(w[0]).max()) for w in ref["walls"]))
    for (fa, ra, na, ba), (fb, rb, nb, bb) in zip(ref["walls"], got["walls"], strict=True):
        assert na == nb and ba == bb
        assert np.abs(np.asarray(fa) - fb).max() <= 1e-12 * scale
        assert abs(ra - rb) <= 1e-12 * scale


def run_side_by_side(mat: yw.WallMaterial, bed: Bed, steps: int, *, grouped: bool,
                     remove_at: int | None = None) -> list[dict]:  # fmt: skip
    """Steps the numpy and the kernel implementations together; returns the numpy steps."""
    tri = die_triangles()
    runs = []
    for method in ("numpy", "kernels"):
        walls = make_walls(tri, mat, method)
        group = yw.MeshGroup(walls, method=method) if grouped else None
        runs.append((walls, group, replace(bed)))
    history = []
    for step in range(steps):
        results = []
        for walls, group, b in runs:
            if step == remove_at:
                if group is not None:
                    group.remove("matrix")
                else:
                    walls[:] = [m for m in walls if m.name != "matrix"]
            results.append(step_all(walls, group, b, step))
            b.x = b.x + b.v * DT
        assert_same_step(*results)
        history.append(results[0])
    return history


def contact_keys(step: dict) -> set[tuple]:
    return {(name, int(k)) for name, r in step.items() if name != "walls" for k in r[3][0]}


@needs_numba
@pytest.mark.parametrize("name", sorted(MATERIALS))
def test_a_die_bed_steps_the_same_with_both_methods(name):
    """A 300-sphere die bed over 40 steps, the walls grouped (the callback's way)."""
    bed = random_bed(300, seed=len(name))
    history = run_side_by_side(MATERIALS[name], bed, 40, grouped=True)
    keys = [contact_keys(s) for s in history]
    assert min(len(k) for k in keys) > 50
    assert any(k - keys[0] for k in keys) and any(keys[0] - k for k in keys)  # made, ended
    assert max(w[3] for w in history[-1]["walls"]) > 1  # a candidate rebuild mid-run
    if name in ("plain", "slippery"):  # both branches of the cap: sliding and sticking
        c, f, _, _ = history[-1][None]
        fn = np.einsum("ij,ij->i", f, c.normal)
        ft = np.linalg.norm(f - fn[:, None] * c.normal, axis=1)
        ratio = ft / (MATERIALS[name].friction * np.abs(fn))
        assert (np.abs(ratio - 1.0) < 1e-9).any()
        assert (ratio < 0.999).any() == (name == "plain")  # slippery: every contact slides


@needs_numba
@pytest.mark.parametrize("name", ["plain", "sjkr", "sjkr2_clip"])
def test_walls_one_by_one_and_a_removed_wall_step_the_same(name):
    bed = random_bed(150, seed=11)
    run_side_by_side(MATERIALS[name], bed, 12, grouped=False, remove_at=8)
    run_side_by_side(MATERIALS[name], bed, 12, grouped=True, remove_at=8)


def features_of(wall: yw.MeshWall, c: ym.Contacts, x: np.ndarray) -> np.ndarray:
    tri = wall.topo.triangles[c.triangle]
    return ym.closest_points(x[c.sphere] - wall.offset, tri[:, 0], tri[:, 1], tri[:, 2])[1]


def corner_bed() -> Bed:
    """Spheres at the die's vertical edges and at its bottom and top rim corners (edges and
    corners of the tube, also from outside it), at the lower punch's rim and mid-side
    (faces)."""
    tri = die_triangles()["matrix"]
    rng = np.random.default_rng(5)
    verts = np.unique(np.round(tri.reshape(-1, 3), 12), axis=0)  # the two rims' vertices
    pts = []
    for vtx in verts[::3]:
        inward = -vtx[:2] / np.linalg.norm(vtx[:2])
        out = -1.0 if vtx[2] < 1e-9 else 1.0  # beyond the open tube's rim
        for lift, depth in ((0.5, 0.3), (0.2, 0.7), (0.0, 0.6), (-1.5, 0.8), (0.5, -0.4)):
            p = vtx.copy()
            p[:2] += depth * R * inward
            p[2] += out * lift * R
            pts.append(p)
    n = len(pts)
    x = np.array(pts) + rng.normal(scale=1e-5, size=(n, 3))
    radius = np.full(n, R)
    return Bed(x, rng.normal(scale=0.1, size=(n, 3)), rng.normal(scale=100.0, size=(n, 3)),
               radius, np.full(n, 3500.0 * 4 / 3 * math.pi * R**3), np.full(n, 2.5e8),
               np.full(n, 0.25))  # fmt: skip


@needs_numba
@pytest.mark.parametrize("name", ["plain", "sjkr", "clip"])
def test_face_edge_and_corner_contacts_are_the_same(name):
    bed = corner_bed()
    run_side_by_side(MATERIALS[name], bed, 6, grouped=True)
    run_side_by_side(MATERIALS[name], bed, 6, grouped=False)
    wall = make_walls({"matrix": die_triangles()["matrix"]}, PLAIN, "kernels")[0]
    c = wall.contacts(bed.x, bed.radius)
    feat = set(features_of(wall, c, bed.x).tolist())
    assert ym.FACE in feat and feat & {ym.EDGE0, ym.EDGE1, ym.EDGE2}
    assert feat & {ym.CORNER0, ym.CORNER1, ym.CORNER2}


@needs_numba
def test_a_sphere_sliding_across_coplanar_triangles_keeps_one_history():
    """A sphere pressed into a die side slides across the side's diagonal (two coplanar
    triangles, one surface): the contact moves to the other triangle and keeps its shear
    history, and one on the punch crosses the fan's spokes; both methods alike."""
    tri = die_triangles()
    n = len(tri["matrix"]) // 2
    apothem = DIE / 2 * math.cos(math.pi / n)
    phi = 2 * math.pi * 0.5 / n  # side 0's normal direction
    half = DIE / 2 * math.sin(math.pi / n)
    normal = np.array([math.cos(phi), math.sin(phi), 0.0])
    along = np.array([-math.sin(phi), math.cos(phi), 0.0])
    d = apothem - 0.97 * R
    x = np.array([d * normal - 0.05 * half * along + [0, 0, 0.015],  # the diagonal's middle
                  [0.003, -2e-5, 0.96 * R]])  # fmt: skip
    v = np.array([0.2 * along + [0, 0, 0.8], [0.0, 1.5, 0.0]])  # up and across
    bed = Bed(x, v, np.zeros((2, 3)), np.full(2, R), np.full(2, 3500.0 * 4 / 3 * math.pi * R**3),
              np.full(2, 2.5e8), np.full(2, 0.25))  # fmt: skip
    mat = replace(PLAIN, friction=10.0)  # sticking: the history grows
    history = run_side_by_side(mat, bed, 60, grouped=True)
    runs = [h[None] for h in history]
    keys = {tuple(h[0].tolist()) for _, _, _, h in runs}
    assert len(keys) == 1  # one history per sphere and surface throughout
    shear = np.array([np.linalg.norm(h[1], axis=1) for _, _, _, h in runs])
    for i in (0, 1):  # the side's sphere, the punch's
        tri_i = np.array([c.triangle[c.sphere == i][0] for c, _, _, _ in runs])
        moved = np.flatnonzero(tri_i[1:] != tri_i[:-1]) + 1
        assert moved.size  # onto another triangle of the same surface
        j = moved[0]  # its shear carried over (still growing, sticking), not restarted
        assert shear[j, i] > shear[j - 1, i] > shear[0, i] > 0.0


@needs_numba
@pytest.mark.parametrize("tolerance", [1e-3, 1e-5])
def test_a_rebuild_finds_the_same_candidates(tolerance):
    """The pair search of a candidate rebuild: the same pairs in the same order, and the
    same candidate geometry, for spheres everywhere in and around the die."""
    rng = np.random.default_rng(6)
    n = 200
    bed = random_bed(300, seed=6)
    x = np.concatenate([bed.x, np.column_stack([rng.uniform(-0.013, 0.013, (n, 2)),
                                                rng.uniform(-0.003, 0.033, n)])])  # fmt: skip
    radius = np.concatenate([bed.radius, R * rng.uniform(0.5, 1.5, n)])
    for name, t in die_triangles(tolerance).items():
        got = []
        for method in ("numpy", "kernels"):
            wall = make_walls({name: t}, PLAIN, method)[0]
            wall.offset = np.array([1e-4, -2e-4, 3e-4])
            wall._rebuild(x, radius, kernels=method == "kernels")
            got.append((wall._cand_s, wall._cand_t, wall._cand_flat))
        (s1, t1, g1), (s2, t2, g2) = got
        assert s1.size > 30
        np.testing.assert_array_equal(s1, s2)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(g1, g2)


@needs_numba
def test_a_dry_evaluation_changes_nothing():
    bed = random_bed(90, seed=2)
    tri = die_triangles()
    for method in ("numpy", "kernels"):
        wall = make_walls({"matrix": tri["matrix"]}, MATERIALS["sjkr"], method)[0]
        c = wall.contacts(bed.x, bed.radius)
        f1, _ = wall.forces(c, bed.v, bed.w[c.sphere], bed.radius, bed.mass, bed.young,
                            bed.poisson, DT)  # fmt: skip
        before = (wall._hist_key.copy(), wall._hist_shear.copy(), wall.force.copy())
        f2, _ = wall.forces(c, bed.v, bed.w[c.sphere], bed.radius, bed.mass, bed.young,
                            bed.poisson, DT, update=False)  # fmt: skip
        assert np.array_equal(wall._hist_key, before[0])
        assert np.array_equal(wall._hist_shear, before[1])
        assert np.array_equal(wall.force, before[2])
        assert c.sphere.size > 10 and not np.array_equal(f1, f2)  # the second step's shear


@needs_numba
def test_each_method_runs_its_own_code(monkeypatch):
    """The equality above compares two implementations: the numpy path calls no kernel,
    the kernel path none of the numpy functions."""
    bed = random_bed(60, seed=4)
    tri = die_triangles()

    def run(method: str) -> None:
        walls = make_walls(tri, PLAIN, method)
        step_all(walls, None, bed, 0)
        step_all(walls, None, bed, 1)
        step_all(walls, yw.MeshGroup(walls, method=method), bed, 2)

    def refuse(*args, **kwargs):
        raise AssertionError("the other method's code was called")

    with monkeypatch.context() as m:
        for name in ("displacement", "candidate_pairs", "find_contacts", "contact_forces",
                     "pairwise_sum"):
            m.setattr(wk, name, refuse)
        run("numpy")
    with monkeypatch.context() as m:
        for name in ("find_contacts", "contact_forces", "radial_components"):
            m.setattr(yw, name, refuse)
        run("kernels")
    assert yw.MeshWall("m", ym.topology(tri["matrix"]), PLAIN, R).method == "kernels"
    assert yw.MeshGroup([]).method == "kernels"
    with pytest.raises(ValueError, match="unknown method"):
        yw.MeshWall("m", ym.topology(tri["matrix"]), PLAIN, R, method="fast")


@needs_numba
@pytest.mark.skipif(bool(os.environ.get("NUMBA_CACHE_DIR")), reason="NUMBA_CACHE_DIR set")
def test_the_compiled_kernels_are_cached_per_numba_version():
    """In __pycache__/numba-<version>/: Debian's numba (YADE) and the virtualenv's, both on
    Python 3.11, would otherwise overwrite each other's cache (numba names it by Python)."""
    import numba

    assert wk.CACHE_DIR is not None and wk.CACHE_DIR.name == f"numba-{numba.__version__}"
    wk.pairwise_sum(np.zeros(3))
    assert any(wk.CACHE_DIR.rglob("wall_kernels.pairwise_sum-*.nbi"))


def test_auto_is_numpy_without_numba(monkeypatch):
    monkeypatch.setattr(wk, "NUMBA", False)
    assert yw.resolve_method("auto") == "numpy"
    assert yw.resolve_method("kernels") == "kernels"  # plain Python kernels, if asked


def kernel_arguments() -> dict:
    """The arguments of each kernel as a group of walls passes them, mid-run."""
    bed = random_bed(200, seed=9)
    tri = die_triangles()
    walls = make_walls(tri, MATERIALS["sjkr"], "kernels")
    group = yw.MeshGroup(walls, method="kernels")
    for step in range(3):
        step_all(walls, group, bed, step)
        bed.x = bed.x + bed.v * DT
    s, t, wall, geom = group._candidates(bed.x, bed.radius)
    find = (bed.x, bed.radius, s, t, wall, geom, group._offsets, group._feature_ok,
            group._surface, group.n_surfaces, ym.FACE_MARGIN)  # fmt: skip
    sphere, triangle, point, normal, overlap, rows = wk.find_contacts(*find)
    material, law, cap, clip = group._kernel_material.get(walls[0].material)
    forces = (sphere, triangle, normal, overlap, point, wall[rows], bed.v,
              np.ascontiguousarray(bed.w[sphere]), group._velocities, bed.radius, bed.mass,
              bed.young, bed.poisson, group._surface, group.n_surfaces, group._hist_key,
              group._hist_shear, material, law, cap, clip, DT, len(walls))  # fmt: skip
    m0 = walls[0]
    moved = (bed.x, m0._ref_x, m0.offset + 1e-7, m0._ref_offset)
    pairs = (bed.x - m0.offset, bed.radius + m0.skin, m0._lo, m0._hi, m0._tri)
    rng = np.random.default_rng(1)
    sphere = rng.integers(0, 50, 400)
    key = sphere * 7 + rng.integers(0, 3, 400)  # with ties
    return {"find_contacts": find, "contact_forces": forces, "displacement": moved,
            "candidate_pairs": pairs,
            "pairwise_sum": (rng.normal(size=300),), "_stable_key_order": (key, sphere, 50)}


@needs_numba
def test_the_hits_are_ordered_as_a_stable_argsort():
    args = kernel_arguments()["_stable_key_order"]
    np.testing.assert_array_equal(wk._stable_key_order(*args),
                                  np.argsort(args[0], kind="stable"))  # fmt: skip


@needs_numba
def test_the_compiled_kernels_are_their_python_functions():
    for name, args in kernel_arguments().items():
        kernel = getattr(wk, name)
        got, want = kernel(*args), kernel.py_func(*args)
        if not isinstance(got, tuple):
            got, want = (got,), (want,)
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert np.asarray(g).shape == np.asarray(w).shape, name
            assert np.asarray(g).size or name == "contact_forces"
            np.testing.assert_array_equal(g, w, err_msg=name)


def test_without_numba_the_kernels_are_plain_python(monkeypatch):
    """Without numba the module warns, naming both install commands, and its kernels are
    the plain functions, which give the compiled kernels' answer."""
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` raises ImportError
    spec = importlib.util.spec_from_file_location("_wall_kernels_plain", wk.__file__)
    assert spec is not None and spec.loader is not None
    plain = importlib.util.module_from_spec(spec)
    with pytest.warns(RuntimeWarning, match="apt-get install python3-numba") as record:
        spec.loader.exec_module(plain)
    assert "pip install numba" in str(record[0].message)
    assert not plain.NUMBA and plain.find_contacts.py_func is plain.find_contacts
    a = np.random.default_rng(3).normal(size=50)
    assert plain.pairwise_sum(a) == a.sum()
    x, ref = np.zeros((4, 3)), np.zeros((4, 3))
    x[2] = [3.0, 0.0, 4.0]
    assert plain.displacement(x, ref, np.array([0.0, 2.0, 0.0]), np.zeros(3)) == 7.0


@pytest.mark.parametrize("method", [
    pytest.param("kernels", marks=needs_numba), "numpy",
])  # fmt: skip
def test_a_group_step_is_contacts_forces_and_their_sums(method):
    """MeshGroup.step (the callback's wall work: with the kernels one compiled call) adds
    to the spheres' forces exactly what contacts + forces + accumulate do, and leaves the
    walls and histories as they do, step after step (a wall removed on the way)."""
    from comparison.yade.bodies import accumulate

    tri = die_triangles()
    bed = random_bed(300, seed=4)
    mat = MATERIALS["sjkr"]
    walls = [make_walls(tri, mat, method) for _ in range(2)]
    groups = [yw.MeshGroup(w, method=method) for w in walls]
    beds = [replace(bed), replace(bed)]
    touched = 0
    for step in range(30):
        if step == 20:
            for g in groups:
                g.remove("matrix")
        base = np.random.default_rng(step).normal(size=(300, 3))
        out = []
        for k, (ws, g, b) in enumerate(zip(walls, groups, beds, strict=True)):
            for m in ws:
                if m.name == "upper_punch":
                    m.offset = np.array([0.0, 0.0, -2e-6 * step])
                    m.velocity = np.array([0.0, 0.0, -0.2])
            fx, tq = base.copy(), 2.0 * base
            if k == 0:
                c = g.contacts(b.x, b.radius)
                f, t = g.forces(c, b.v, b.w[c.sphere], b.radius, b.mass, b.young, b.poisson, DT)
                if c.sphere.size:
                    accumulate(fx, c.sphere, f.T)
                    accumulate(tq, c.sphere, t.T)
                touched = max(touched, c.sphere.size)
            else:
                g.step(b.x, b.v, b.w, b.radius, b.mass, b.young, b.poisson, DT, fx, tq)
            out.append((fx, tq, g._hist_key, g._hist_shear,
                        [(m.force.tolist(), m.radial_force, m.n_contacts) for m in ws]))
            b.x = b.x + b.v * DT
        (f1, t1, k1, s1, w1), (f2, t2, k2, s2, w2) = out
        np.testing.assert_array_equal(f1, f2)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(k1, k2)
        np.testing.assert_array_equal(s1, s2)
        assert w1 == w2
    assert touched > 50
