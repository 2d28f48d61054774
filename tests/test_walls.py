"""The LIGGGHTS mesh contacts of ``comparison.yade.mesh`` and ``comparison.yade.walls``.

Pure parts (topology of the die meshes, closest points) are checked against
answers known without the code; the forces against LIGGGHTS itself: spheres
pressed into the die wall at the middle of a side and close to its corners (on
both sides of each corner: the shared edge is active in one side only), with
velocities and spins, at every tolerance of the study's Table 2 (8 to 233
sides). LIGGGHTS's ``run 0`` computes the forces of the given state (no shear
history yet: the tangential force is the damping of the relative velocity,
which exercises the levers and the relative velocity), and the model must give
the same force and torque on every sphere.
"""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest

from comparison import laws, simulators
from comparison.inputs import geometry
from comparison.liggghts import deck as liggghts_deck
from comparison.yade import mesh as ym
from comparison.yade import walls as yw

R = 1.05e-3
DIE = 0.022
TOLERANCES = (1e-3, 1e-4, 1e-5, 1e-6)  # Table 2: 8, 24, 74, 233 sides
PARTICLE = {"young": 2.5e8, "poisson": 0.25, "density": 3500.0}
WALL = {"young": 2.0e8, "poisson": 0.25}
MU, E_REST = 0.5, 0.2


def meshes(tolerance: float, tmp_path=None) -> dict[str, np.ndarray]:
    geom = geometry.DieGeometry(DIE, 0.030, DIE, 0.0, 0.025, tolerance)
    out = {}
    for name, mesh in geometry.die_meshes(geom).items():
        out[name] = mesh.vertices[mesh.faces]
        if tmp_path is not None:
            geometry.write_stl(mesh, tmp_path / f"{name}.stl")
    return out


@pytest.mark.parametrize("tolerance", TOLERANCES)
def test_die_tube_topology(tolerance):
    tri = meshes(tolerance)["matrix"]
    n = len(tri) // 2
    topo = ym.topology(tri)
    assert topo.surface.max() + 1 == n  # one coplanar surface per side
    assert np.array_equal(topo.surface, np.repeat(np.arange(n), 2))
    # triangle 2k = (bottom k, top k, bottom k+1), 2k+1 = (bottom k+1, top k, top k+1):
    # edge 0 of 2k is the vertical edge at vertex k, edge 2 of 2k+1 the one at k+1,
    # edge 1 of 2k / edge 0 of 2k+1 the diagonal (coplanar: inactive in both)
    left = topo.edge_active[0::2, 0]
    right = topo.edge_active[1::2, 2]
    assert not topo.edge_active[0::2, 1].any() and not topo.edge_active[1::2, 0].any()
    # the later triangle in the file keeps a shared edge: side k owns vertex k (k >= 1),
    # side n-1 also owns vertex 0
    assert left[1:].all() and not left[0]
    assert right[-1] and not right[:-1].any()
    # rims (bottom and top edges) are boundary edges: active
    assert topo.edge_active[0::2, 2].all() and topo.edge_active[1::2, 1].all()


@pytest.mark.parametrize("tolerance", TOLERANCES)
def test_punch_fan_topology(tolerance):
    tri = meshes(tolerance)["lower_punch"]
    topo = ym.topology(tri)
    assert topo.surface.max() == 0  # one flat face
    # (centre, rim k, rim k+1): spokes 0 and 2 inactive, the rim edge 1 active
    assert not topo.edge_active[:, [0, 2]].any() and topo.edge_active[:, 1].all()
    assert not topo.corner_active[:, 0].any()  # the centre: no active edge there
    # every rim vertex is active in exactly one triangle: the later one
    assert topo.corner_active[:, 1:].sum() == len(tri)


def test_closest_points_against_sampling():
    rng = np.random.default_rng(7)
    k = 400
    a, b, c = (rng.normal(size=(k, 3)) for _ in range(3))
    p = 2.0 * rng.normal(size=(k, 3))
    q, feat = ym.closest_points(p, a, b, c)
    u, v = np.meshgrid(np.linspace(0, 1, 301), np.linspace(0, 1, 301))
    keep = u + v <= 1.0
    u, v = u[keep], v[keep]
    for i in range(0, k, 20):  # a dense sampling of each triangle is never nearer
        pts = a[i] + u[:, None] * (b[i] - a[i]) + v[:, None] * (c[i] - a[i])
        best = np.min(np.linalg.norm(pts - p[i], axis=1))
        got = np.linalg.norm(q[i] - p[i])
        assert got <= best + 1e-12 and best - got < 2e-2
    assert set(np.unique(feat)) <= set(range(7))
    # a point straight above the face projects onto it
    q, feat = ym.closest_points(
        np.array([[0.2, 0.2, 1.0]]), np.zeros((1, 3)), np.array([[1.0, 0, 0]]),
        np.array([[0, 1.0, 0]]),
    )  # fmt: skip
    assert feat[0] == ym.FACE and np.allclose(q, [[0.2, 0.2, 0.0]])


def wall_spheres(tolerance: float) -> np.ndarray:
    """Sphere centres pressed into the die wall: mid-side and near both sides of corners.

    Near a corner a sphere at distance ``s`` from it along its side, ``h`` from its
    side's plane, reaches the neighbouring side through that side's face when
    ``s < h tan(2π/n)``, and only through the shared edge when ``s`` is larger and
    ``s² + h² < r²``: there the edge's owner decides (one of the two sides).
    """
    n = geometry.segments_for_tolerance(DIE / 2, tolerance)
    rim = DIE / 2
    apothem = rim * math.cos(math.pi / n)
    half = rim * math.sin(math.pi / n)  # half a side
    cases = [(None, 0.95), (None, 0.8)]  # (distance from the corner, h / R); None: mid-side
    for s in (0.02e-3, 0.15e-3, 0.3e-3):
        cases += [(s, 0.9), (-s, 0.9)]  # + : towards the side's end, - : towards its start
    pts = []
    z = 1.5 * R
    for k, (s, h) in enumerate(cases):
        side = (n - 1 + 3 * k) % n  # different sides, the last one (owner of vertex 0) first
        phi = 2 * math.pi * (side + 0.5) / n  # the side's normal direction
        t = 0.0 if s is None else math.copysign(half - abs(s), s)  # from the side's middle
        d = apothem - h * R
        c, sn = math.cos(phi), math.sin(phi)
        pts.append((d * c - t * sn, d * sn + t * c, z))
        z += 2.5 * R
    return np.array(pts)


def model_forces(tri, x, v, w, clip=False):
    mat = yw.WallMaterial(WALL["young"], WALL["poisson"], MU, E_REST, clip=clip)
    wall = yw.MeshWall("matrix", ym.topology(tri), mat, skin=0.25 * R)
    k = len(x)
    radius = np.full(k, R)
    mass = np.full(k, PARTICLE["density"] * 4 / 3 * math.pi * R**3)
    young = np.full(k, PARTICLE["young"])
    poisson = np.full(k, PARTICLE["poisson"])
    c = wall.contacts(x, radius)
    f, tq = wall.forces(c, v, w[c.sphere], radius, mass, young, poisson, 0.0)
    F = np.zeros((k, 3))
    T = np.zeros((k, 3))
    np.add.at(F, c.sphere, f)
    np.add.at(T, c.sphere, tq)
    return F, T, np.bincount(c.sphere, minlength=k)


def test_contact_counts_per_sphere():
    tri = meshes(1e-5)["matrix"]
    x = wall_spheres(1e-5)
    _, _, count = model_forces(tri, x, np.zeros_like(x), np.zeros_like(x))
    # a shallow sphere mid-side touches its side only; near a corner a sphere touches the
    # neighbouring side through its face (close to the corner) or through the shared edge,
    # but only where the neighbour owns that edge: of the pair (s, -s) at 0.15 mm one
    # sphere has the edge contact, the other not
    assert count.tolist() == [1, 2, 2, 2, 2, 1, 2, 1]
    n = len(tri) // 2
    assert DIE / 2 * math.sin(math.pi / n) < R  # the sides are narrower than a sphere


def liggghts_forces(tmp_path, stl, x, v, w):
    """Forces and torques LIGGGHTS's ``run 0`` computes on spheres at ``x`` against ``stl``."""
    atoms = [
        liggghts_deck.Atom(i + 1, 1, R, PARTICLE["density"], tuple(p), tuple(vv), tuple(ww))
        for i, (p, vv, ww) in enumerate(zip(x.tolist(), v.tolist(), w.tolist(), strict=True))
    ]
    box = liggghts_deck.Box((-0.02, -0.02, -0.01), (0.02, 0.02, 0.06))
    (tmp_path / "data.txt").write_text(liggghts_deck.data_file(atoms, 2, box, "wall test"))
    model = liggghts_deck.granular_model("none", None, 0.0)
    lines = [
        "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
        "communicate single vel yes", "units si", "read_data data.txt",
        "neighbor 0.0005 bin", "neigh_modify delay 0",
        *liggghts_deck.material_lines(
            [PARTICLE["young"], WALL["young"]], [PARTICLE["poisson"], WALL["poisson"]],
            restitution=E_REST, friction=MU,
        ),
        model.pair_style(), "pair_coeff * *", "timestep 1e-7",
        f"fix die all mesh/surface file {stl} type 2",
        model.wall_gran("walls", ["die"]),
        "fix integrate all nve/sphere",
        "dump d all custom 1 forces.txt id fx fy fz tqx tqy tqz",
        'dump_modify d sort id format "%d %.17g %.17g %.17g %.17g %.17g %.17g"',
        "run 0",
    ]  # fmt: skip
    (tmp_path / "in.walls").write_text("\n".join(lines) + "\n")
    exe = simulators.executable("liggghts")
    out = subprocess.run(
        [exe, "-in", "in.walls", "-log", "none"], cwd=tmp_path, capture_output=True, text=True,
        errors="replace", timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    rows = (tmp_path / "forces.txt").read_text().split("ITEM: ATOMS")[1].splitlines()[1:]
    data = np.array([[float(v) for v in r.split()] for r in rows if r.strip()])
    assert len(data) == len(x)
    return data[:, 1:4], data[:, 4:7]


@pytest.mark.liggghts
@pytest.mark.parametrize("tolerance", TOLERANCES)
def test_die_wall_forces_match_liggghts(tolerance, tmp_path):
    tri = meshes(tolerance, tmp_path)["matrix"]
    x = wall_spheres(tolerance)
    rng = np.random.default_rng(int(-math.log10(tolerance)))
    v = 0.05 * rng.normal(size=x.shape)
    w = 50.0 * rng.normal(size=x.shape)
    f_l, t_l = liggghts_forces(tmp_path, "matrix.stl", x, v, w)
    f_m, t_m, count = model_forces(tri, x, v, w)
    scale = np.abs(f_l).max()
    assert scale > 1.0  # real contacts
    assert np.abs(f_m - f_l).max() <= 1e-9 * scale
    assert np.abs(t_m - t_l).max() <= 1e-9 * scale * R
    # the corner spheres do get a second (edge) contact where LIGGGHTS gives one
    assert (count == 2).any()
    # without the edge rule (every edge active, as YADE's facets) the forces would differ
    topo = ym.topology(tri)
    loose = ym.Topology(topo.triangles, topo.normals, np.ones_like(topo.edge_active),
                        topo.corner_active, topo.surface)  # fmt: skip
    wall = yw.MeshWall("m", loose, yw.WallMaterial(WALL["young"], WALL["poisson"], MU, E_REST),
                       skin=0.25 * R)  # fmt: skip
    c = wall.contacts(x, np.full(len(x), R))
    if tolerance <= 1e-4:  # at 8 sides (45°) every corner is reached through a face
        assert c.sphere.size > count.sum()


def test_hertz_force_of_a_face_contact():
    """A sphere at rest against a side: the analytic Hertz force, along the side's normal."""
    tri = meshes(1e-5)["matrix"]
    n = len(tri) // 2
    apothem = DIE / 2 * math.cos(math.pi / n)
    delta = 1e-5
    phi = 2 * math.pi * 0.5 / n
    x = np.array([[(apothem - R + delta) * math.cos(phi), (apothem - R + delta) * math.sin(phi),
                   0.01]])  # fmt: skip
    f, t, count = model_forces(tri, x, np.zeros((1, 3)), np.zeros((1, 3)))
    ystar = laws.effective_young(PARTICLE["young"], PARTICLE["poisson"], WALL["young"],
                                 WALL["poisson"])  # fmt: skip
    expected = 4.0 / 3.0 * ystar * math.sqrt(R) * delta**1.5
    assert count[0] == 1
    assert math.isclose(np.linalg.norm(f[0]), expected, rel_tol=1e-6)
    assert np.allclose(f[0, :2] / np.linalg.norm(f[0, :2]), [-math.cos(phi), -math.sin(phi)])
    assert np.abs(t).max() == 0.0


def test_a_group_of_walls_is_the_walls_one_by_one():
    """MeshGroup (the callback's one numpy pass over the die and both punches) gives each
    sphere the forces and torques, and each wall the reaction, radial force and contact
    count, of the walls evaluated one by one, over steps with a moving punch (shear
    histories included) and after one wall is removed."""
    tri = meshes(1e-4)
    rng = np.random.default_rng(3)
    x = np.concatenate([
        wall_spheres(1e-4),  # pressed into the die wall
        [[0.002, 0.001, 0.9 * R], [0.008, -0.003, 0.95 * R]],  # on the lower punch
        [[-0.004, 0.002, 0.025 - 0.9 * R], [0.0095, 0.0, 0.025 - 0.8 * R]],  # upper punch
    ])  # fmt: skip
    k = len(x)
    v = rng.normal(scale=0.05, size=(k, 3))
    w = rng.normal(scale=50.0, size=(k, 3))
    radius, mass = np.full(k, R), np.full(k, PARTICLE["density"] * 4 / 3 * math.pi * R**3)
    young, poisson = np.full(k, PARTICLE["young"]), np.full(k, PARTICLE["poisson"])
    mat = yw.WallMaterial(WALL["young"], WALL["poisson"], MU, E_REST)

    def walls() -> list:
        return [yw.MeshWall(n, ym.topology(t), mat, skin=0.25 * R) for n, t in tri.items()]

    alone, grouped = walls(), walls()
    group = yw.MeshGroup(grouped)
    dt = 2e-6
    for step in range(4):
        if step == 3:
            alone = [m for m in alone if m.name != "matrix"]
            group.remove("matrix")
        F1, T1 = np.zeros((k, 3)), np.zeros((k, 3))
        for m in alone + [g for g in grouped if g.name == "upper_punch"]:
            if m.name == "upper_punch":
                m.offset = np.array([0.0, 0.0, -2e-6 * step])
                m.velocity = np.array([0.0, 0.0, -1.0])
        for m in alone:
            c = m.contacts(x, radius)
            f, t = m.forces(c, v, w[c.sphere], radius, mass, young, poisson, dt)
            np.add.at(F1, c.sphere, f)
            np.add.at(T1, c.sphere, t)
        c = group.contacts(x, radius)
        f, t = group.forces(c, v, w[c.sphere], radius, mass, young, poisson, dt)
        F2, T2 = np.zeros((k, 3)), np.zeros((k, 3))
        np.add.at(F2, c.sphere, f)
        np.add.at(T2, c.sphere, t)
        scale = np.abs(F1).max()
        assert scale > 0.0 and np.abs(F2 - F1).max() <= 1e-12 * scale
        assert np.abs(T2 - T1).max() <= 1e-12 * np.abs(T1).max()
        for m in alone:
            g = next(g for g in grouped if g.name == m.name)
            assert g.n_contacts == m.n_contacts > 0
            np.testing.assert_allclose(g.force, m.force, rtol=1e-12, atol=1e-12 * scale)
            assert g.radial_force == pytest.approx(m.radial_force, rel=1e-12, abs=1e-12 * scale)
        x = x + v * dt
    assert next(g for g in grouped if g.name == "matrix").n_contacts == 0


@pytest.mark.parametrize("tolerance", TOLERANCES)
def test_a_sphere_over_the_punch_centre_or_a_fan_edge_has_its_one_contact(tolerance):
    """Above the fan's centre vertex (shared by every triangle) or exactly above a shared
    radial edge the projection lies on a triangle's boundary: within round-off outside
    each, and the shared features are inactive. The face contact must not be lost (it
    was, intermittently: a single sphere squeezed between the punches fell through)."""
    tri = meshes(tolerance)["lower_punch"]
    n = len(tri)
    edge = 2.0 * math.pi / n  # a radial edge of the fan (vertices at multiples of it)
    centres = [(0.0, 0.0), (1.25e-9, -7e-26), (3e-3 * math.cos(edge), 3e-3 * math.sin(edge)),
               (-5e-3, 0.0)]
    for h in (0.9 * R, 0.8 * R + 1e-13):
        x = np.array([[cx, cy, h] for cx, cy in centres])
        F, _, count = model_forces(tri, x, np.zeros_like(x), np.zeros_like(x))
        assert count.tolist() == [1] * len(centres), (h, count)
        ystar = laws.effective_young(PARTICLE["young"], PARTICLE["poisson"], WALL["young"],
                                     WALL["poisson"])
        delta = R - h
        expected = 4.0 / 3.0 * ystar * math.sqrt(R * delta) * delta
        np.testing.assert_allclose(F[:, 2], expected, rtol=1e-9)
