"""The callback's compiled sphere–facet pass against YADE's own facet contacts.

Pure parts (no simulator): the facet constants and the wall law constants. Inside YADE
(marker ``yade``): a few spheres touching facets at their faces (from either side),
edges and vertices, one of them moving, are stepped once with YADE's own
``Ig2_Facet_Sphere_ScGeom(hertzian=True)`` + Mindlin and once with the callback
computing every sphere–facet contact (``callback_cap=True`` on plain Hertz–Mindlin):
the forces and torques on every sphere and facet agree to ~1e-12 of their scale at
the first (frozen) step and at every step after it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from comparison import laws
from comparison.simulators import run_yade
from comparison.yade import facet_kernel as fk
from comparison.yade.facet_pass import wall_law_constants

R = 1.0e-3

#: facets (vertices, world frame) and spheres (centre, velocity, spin) of the probe
FACETS = [
    [(0.0, 0.0, 0.0), (0.02, 0.0, 0.002), (0.003, 0.018, -0.001)],
    [(0.02, 0.0, 0.002), (0.024, 0.02, 0.0), (0.003, 0.018, -0.001)],  # shares an edge
    [(0.05, 0.0, 0.0), (0.06, 0.0, 0.0), (0.05, 0.01, 0.0)],  # moves (velocity below)
]
FACET_VELOCITY = {2: (0.0, 0.0, 0.05)}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _spheres() -> list[dict]:
    f0 = np.array(FACETS[0])
    n0 = _unit(np.cross(f0[1] - f0[0], f0[2] - f0[0]))
    centre0 = f0.mean(axis=0)
    out = []
    # face contacts, in front of and behind facet 0
    out.append((centre0 + (R - 8e-6) * n0, (0.3, -0.2, -0.05), (0.0, 80.0, -30.0)))
    out.append((centre0 + 0.002 * (f0[1] - f0[0]) / 0.02 - (R - 6e-6) * n0, (-0.4, 0.1, 0.02),
                (20.0, 0.0, 50.0)))  # fmt: skip
    # edge contact: beyond edge v2-v0 of facet 0 (nothing else there)
    mid = 0.5 * (f0[0] + f0[2])
    out_dir = _unit(np.cross(n0, f0[2] - f0[0])) * -1.0
    out.append((mid + (R - 9e-6) * _unit(out_dir + 0.5 * n0), (0.1, 0.3, -0.1), (5.0, 5.0, 5.0)))
    # vertex contact: beyond vertex 0 of facet 0
    away = _unit(-(f0[1] - f0[0]) - (f0[2] - f0[0]) + 0.3 * n0)
    out.append((f0[0] + (R - 7e-6) * away, (-0.2, -0.2, 0.3), (0.0, -60.0, 10.0)))
    # on the shared edge of facets 0 and 1: two contacts
    e = 0.5 * (f0[1] + f0[2])
    out.append((e + (R - 10e-6) * n0, (0.5, 0.5, -0.05), (40.0, 0.0, 0.0)))
    # a sphere under the moving facet 2 (its face), the facet coming up
    f2 = np.array(FACETS[2])
    out.append((f2.mean(axis=0) - np.array([0, 0, R - 5e-6]), (0.2, 0.0, 0.0), (0.0, 0.0, 0.0)))
    return [
        {"pos": [float(c) for c in p], "vel": list(v), "spin": list(w)} for p, v, w in out
    ]


PROBE = r"""
import json, sys
from yade import O, utils, Vector3
from comparison.yade import engines as yc
from comparison.yade.model import ContactModel

doc = json.load(open(sys.argv[1]))
mu, e = 0.3, 0.6
plain = ContactModel("sjkr2", 0.0, mu, e, friction_cap="hertz")
own = ContactModel("sjkr2", 0.0, mu, e, friction_cap="hertz_minus_cohesion",
                   callback_cap=True, wall_cohesion=doc["wall_cohesion"])
model = plain if doc["mode"] in ("native", "switch") else own
pmat = O.materials.append(yc.frict_mat(model, 6.3e10, 0.2, 2500.0, wall=False))
wmat = O.materials.append(yc.frict_mat(model, 2.1e11, 0.3, 7800.0, wall=True))
ids = []
for s in doc["spheres"]:
    b = utils.sphere(tuple(s["pos"]), doc["radius"], material=pmat)
    b.state.vel = Vector3(*s["vel"])
    b.state.angVel = Vector3(*s["spin"])
    ids.append(O.bodies.append(b))
facet_ids = []
for k, tri in enumerate(doc["facets"]):
    f = utils.facet([tuple(v) for v in tri], fixed=True, material=wmat)
    fid = O.bodies.append(f)
    facet_ids.append(fid)
    if str(k) in doc["facet_velocity"]:
        O.bodies[fid].state.vel = Vector3(*doc["facet_velocity"][str(k)])
rows, real, sliding = [], [], []
def record():
    row = []
    for i in ids + facet_ids:
        f, t = O.forces.f(i), O.forces.t(i)
        row.append([f[0], f[1], f[2], t[0], t[1], t[2]])
    rows.append(row)
    real.append(O.interactions.countReal())
    sliding.append(sum(1 for i in O.interactions if i.isReal and i.phys.isSliding))
from yade import PyRunner
import __main__
__main__._probe_record = record
def install(model):
    engines, cb = yc.install(model, [doc["radius"]] * len(ids), facet_ids=facet_ids,
                             extra_engines=[PyRunner(command="_probe_record()", iterPeriod=1,
                                                     initRun=True)])
    O.engines = engines
    return cb
cb = install(model)
O.dt = 2e-7
if doc["mode"] == "switch":  # YADE's own contacts first, then the callback adopts them
    O.run(doc["switch_at"], True)
    cb = install(own)  # install() hands YADE's interactions over (adopt_interactions)
    O.run(doc["steps"] - doc["switch_at"], True)
else:
    O.run(doc["steps"], True)
out = {"rows": rows, "real": real, "sliding": sliding, "all": len(O.interactions),
       "callback": cb.stats() if cb is not None else None}
print("PROBE_JSON " + json.dumps(out))
"""


def _probe(tmp_path: Path, mode: str, wall_cohesion: bool = False, steps: int = 60,
           switch_at: int = 0) -> dict:  # fmt: skip
    work = tmp_path / f"{mode}-{wall_cohesion}"
    work.mkdir()
    doc = {
        "mode": mode,
        "wall_cohesion": wall_cohesion,
        "steps": steps,
        "switch_at": switch_at,
        "radius": R,
        "spheres": _spheres(),
        "facets": FACETS,
        "facet_velocity": {str(k): v for k, v in FACET_VELOCITY.items()},
    }
    (work / "doc.json").write_text(json.dumps(doc))
    script = work / "probe.py"
    script.write_text(PROBE)
    log = work / "yade.log"
    outcome = run_yade(script, [str(work / "doc.json")], work, log=log, timeout=600)
    text = log.read_text(errors="replace")
    assert outcome.returncode == 0, text[-3000:]
    line = next(ln for ln in text.splitlines() if ln.startswith("PROBE_JSON "))
    return json.loads(line.split(" ", 1)[1])


@pytest.mark.yade
@pytest.mark.parametrize("wall_cohesion", [False, True], ids=["cap-hertz", "cap-reduced"])
def test_facet_pass_reproduces_yades_facet_contacts(tmp_path, wall_cohesion):
    native = _probe(tmp_path, "native")
    own = _probe(tmp_path, "callback", wall_cohesion)
    a = np.array(native["rows"])  # (steps, bodies, 6)
    b = np.array(own["rows"])
    assert a.shape == b.shape
    ns = len(_spheres())
    # every sphere touches a facet at step 0 (YADE's own contacts: one each, two on the edge)
    assert native["real"][0] == ns + 1
    assert np.all(np.abs(a[0, :ns, :3]).max(axis=1) > 0.0)
    # the callback's run: YADE holds no sphere–facet interaction at all
    assert max(own["real"]) == 0 and own["all"] == 0
    assert own["callback"]["facet_rebuilds"] >= 1
    fscale = np.abs(a[:, :, :3]).max()
    tscale = np.abs(a[:, :ns, 3:]).max()
    # the first step (no history, the frozen state) and every step after it
    err_f = np.abs(a[:, :, :3] - b[:, :, :3]).max(axis=(1, 2)) / fscale
    err_t = np.abs(a[:, :ns, 3:] - b[:, :ns, 3:]).max(axis=(1, 2)) / tscale
    print(f"max relative difference: force {err_f.max():.3g} (step 0: {err_f[0]:.3g}), torque "
          f"{err_t.max():.3g}; contacts {native['real'][::5]}, sliding {native['sliding'][::5]}")
    assert max(native["sliding"]) >= 2  # the cap is met
    for step in range(a.shape[0]):
        df = np.abs(a[step, :, :3] - b[step, :, :3]).max()
        dt = np.abs(a[step, :ns, 3:] - b[step, :ns, 3:]).max()
        assert df <= 1e-12 * fscale, (step, df / fscale)
        assert dt <= 1e-12 * tscale, (step, dt / tscale)
    # the facets' torques: YADE applies them at the contact point too
    ft = np.abs(a[:, ns:, 3:]).max()
    assert np.abs(a[:, ns:, 3:] - b[:, ns:, 3:]).max() <= 1e-12 * max(ft, 1e-300)


@pytest.mark.yade
def test_the_callback_adopts_yades_facet_contacts_mid_contact(tmp_path):
    """YADE's own contacts for 6 steps, then the callback takes their shear history over
    (``adopt_interactions``): the forces go on as YADE's own."""
    native = _probe(tmp_path, "native")
    switched = _probe(tmp_path, "switch", switch_at=6)
    a, b = np.array(native["rows"]), np.array(switched["rows"])
    assert native["real"][6] >= 5 and max(switched["real"][7:]) == 0
    scale = np.abs(a[:, :, :3]).max()
    assert np.abs(a[:, :, :3] - b[:, :, :3]).max() <= 1e-12 * scale


# ------------------------------------------------------------------ pure parts


def test_facet_constants_of_a_right_triangle():
    # vertices relative to the inscribed-circle centre of the 3-4-5 triangle (icr = 1)
    c = np.array([1.0, 1.0, 0.0])
    v = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 3.0, 0.0]]) - c
    normal, ne, icr, vl, vu = fk.facet_constants(v[None])
    np.testing.assert_allclose(normal[0], [0, 0, 1])
    assert icr[0] == pytest.approx(1.0, rel=1e-15)
    np.testing.assert_allclose(ne[0, 0], [0, -1, 0], atol=1e-15)  # edge 0 along x, outwards -y
    np.testing.assert_allclose(vl[0], np.linalg.norm(v, axis=1))
    np.testing.assert_allclose(vu[0] * vl[0][:, None], v, atol=1e-15)


def test_facet_candidates_box_and_reach():
    x = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 1.2], [5.0, 0.0, 0.0]])
    lo = np.array([[-1.0, -1.0, 0.0]])
    hi = np.array([[1.0, 1.0, 0.0]])
    ps, pk = fk.facet_candidates(x, np.array([0.5, 0.5, 0.5]), lo, hi, 0.1)
    assert ps.tolist() == [0] and pk.tolist() == [0]


@pytest.mark.parametrize("law", ["sjkr", "sjkr2", "linear"])
def test_wall_law_constants_give_laws_wall_force(law):
    r = np.array([1e-3, 2e-3])
    code, coh = wall_law_constants(law, 3e6, r)
    for delta in (1e-6, 1e-4):
        want = np.asarray(laws.cohesion_force(law, 3e6, delta, r))
        if code == fk.WALL_LAW_LINEAR:
            got = coh * delta
        else:
            got = coh * (math.pi * (r * r - (r - delta) ** 2))
        np.testing.assert_allclose(got, want, rtol=1e-12)


def _closest_point_on_triangle(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Brute force: the nearest of the plane projection (if inside) and the three edges."""
    n = _unit(np.cross(b - a, c - a))
    q = p - np.dot(p - a, n) * n
    cands = []
    bary = np.linalg.solve(np.array([b - a, c - a, n]).T, q - a)
    if bary[0] >= 0 and bary[1] >= 0 and bary[0] + bary[1] <= 1:
        cands.append(q)
    for u, v in ((a, b), (b, c), (c, a)):
        t = np.clip(np.dot(p - u, v - u) / np.dot(v - u, v - u), 0.0, 1.0)
        cands.append(u + t * (v - u))
    return min(cands, key=lambda z: np.linalg.norm(p - z))


def test_facet_geometry_is_the_nearest_point_of_an_acute_triangle():
    """Face, edge and vertex contacts: the force along the line to the triangle's nearest
    point, its size kno δ^1.5 with δ = r − distance (spheres at rest)."""
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, 0.05], [0.4, 0.9, -0.1]])
    # the centre of a YADE facet (its state.pos) is the inscribed circle's
    side = [np.linalg.norm(tri[(i + 1) % 3] - tri[(i + 2) % 3]) for i in range(3)]
    centre = sum(side[i] * tri[i] for i in range(3)) / sum(side)
    normal, ne, icr, vl, vu = fk.facet_constants((tri - centre)[None])
    rng = np.random.default_rng(3)
    r = 0.3
    kinds = set()
    for _ in range(300):
        x = centre + rng.uniform(-0.9, 0.9, 3)
        near = _closest_point_on_triangle(x, *tri)
        dist = np.linalg.norm(x - near)
        if not dist < r:
            continue
        kinds.add(int(any(np.linalg.norm(near - v) < 1e-12 for v in tri)))  # 1: a vertex
        f, t = np.zeros((1, 3)), np.zeros((1, 3))
        ff, ft = np.zeros((1, 3)), np.zeros((1, 3))
        z3 = np.zeros((1, 3))
        fk.facet_forces(
            x[None], z3, z3, np.array([r]), np.array([1.0]), centre[None], z3, z3, normal, ne,
            icr, vl, vu, np.array([0]), np.array([0]), np.array([2.0]), np.array([1.0]),
            np.zeros(1), fk.WALL_LAW_NONE, 0.0, 0.0, 0.3, fk.CAP_HERTZ, True, 1e-6, False,
            np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, dtype=bool), f, t, ff, ft,
            np.zeros((1, 6)),
        )  # fmt: skip
        want = 2.0 * (r - dist) ** 1.5 * (x - near) / dist
        np.testing.assert_allclose(f[0], want, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ff[0], -want, rtol=1e-9, atol=1e-12)
    assert kinds == {0, 1}  # vertex contacts among face/edge ones


def test_facet_pass_keeps_history_across_rebuilds_and_forgets_removed_facets():
    from comparison.yade.bodies import Bodies
    from comparison.yade.facet_pass import FacetPass
    from comparison.yade.model import ContactModel

    tri = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]) * 1e-2
    side = [np.linalg.norm(tri[(i + 1) % 3] - tri[(i + 2) % 3]) for i in range(3)]
    centre = sum(side[i] * tri[i] for i in range(3)) / sum(side)
    b = Bodies.build([R], [6.3e10], [0.2], [1e-5], 0.6, facets={1: (2.1e11, 0.3)})
    model = ContactModel("sjkr2", 0.0, 0.3, 0.6, friction_cap="hertz_minus_cohesion",
                         callback_cap=True)  # fmt: skip
    fp = FacetPass(b, model, [1], (tri - centre)[None], skin=0.25 * R)
    x = np.array([[centre[0], centre[1], R - 1e-6]])
    v = np.array([[0.1, 0.0, 0.0]])
    z = np.zeros((1, 3))
    fc = centre[None].copy()

    def step(fcentre: np.ndarray) -> np.ndarray:
        f, t = np.zeros((1, 3)), np.zeros((1, 3))
        ff, _ = fp.forces(x, v, z, fcentre, z, z, 1e-7, False, f, t)
        assert ff.shape == (fcentre.shape[0], 3)
        np.testing.assert_allclose(ff.sum(axis=0), -f[0], rtol=1e-15)
        return f

    f1 = step(fc)
    assert f1[0, 2] > 0 and f1[0, 0] < 0  # pushed up, friction against the motion
    shear = fp.shear.copy()
    fp.rebuild(x, fc)  # a rebuild keeps the pair's history
    np.testing.assert_array_equal(fp.shear, shear)
    assert fp.live.all() and fp.rebuilds == 2
    step(fc + np.array([[0.0, 0.0, 0.2 * R]]))  # the facet moved beyond half the skin
    assert fp.rebuilds == 3 and fp.state_of(0)[0] == 1
    fp.remove([1])
    f = step(np.zeros((0, 3)))
    assert not f.any() and fp.contacts()[0].size == 0
