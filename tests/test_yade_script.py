"""The public engine (comparison.yade.script) in real YADE runs.

A scene whose spheres have other ids, with spheres inserted and erased mid-run, gives
every live pair the forces of the same scene built in order; bad parameters and
unsupported scenes are refused with the parameter named; ``-j 2`` gives ``-j 1``'s forces.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from comparison.simulators import run_yade

pytestmark = pytest.mark.yade

PROBE = r'''
import json, sys
from yade import O, utils
from yade import (ForceResetter, InsertionSortCollider, Bo1_Sphere_Aabb, Bo1_Wall_Aabb,
                  Bo1_Facet_Aabb, Bo1_Box_Aabb, InteractionLoop, Ig2_Sphere_Sphere_ScGeom,
                  Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin,
                  NewtonIntegrator, FrictMat, PyRunner)
from comparison.yade.script import add_cohesion, CohesionError

doc = json.load(open(sys.argv[1]))
mode = doc["mode"]
O.materials.append(FrictMat(young=5e6, poisson=0.3, density=2500, frictionAngle=0.4))
O.engines = [ForceResetter(),
             InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb(), Bo1_Facet_Aabb(),
                                    Bo1_Box_Aabb()], verletDist=-0.3),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_MindlinPhys()],
                             [Law2_ScGeom_MindlinPhys_Mindlin()]),
             NewtonIntegrator(damping=0.0, gravity=(0, 0, -9.81))]
O.dt = doc["dt"]
spheres = doc["spheres"]          # [x, y, z, r, vx, vy, vz, wx, wy, wz]
late = set(doc["late"])           # inserted at step doc["insert_at"] in the shuffled scene
tag = {}                          # body id -> index in spheres


def sphere(k, steps=0):
    x, y, z, r, vx, vy, vz, wx, wy, wz = spheres[k]
    # the leapfrog's free flight for `steps` steps: v += g dt, then x += v dt
    dt, g = O.dt, -9.81
    b = utils.sphere((x + steps * vx * dt, y + steps * vy * dt,
                      z + steps * vz * dt + g * dt * dt * steps * (steps + 1) / 2), r)
    b.state.vel = (vx, vy, vz + steps * g * dt)
    b.state.angVel = (wx, wy, wz)
    i = O.bodies.append(b)
    tag[i] = k
    return i


def floor():
    return O.bodies.append(utils.wall((0, 0, 0), axis=2))


def decoy(x):
    return O.bodies.append(utils.sphere((x, 0.5, 0.5), 0.001))


if mode == "ordered":
    for k in range(len(spheres)):
        sphere(k)
    floor()
else:
    floor()
    decoys = [decoy(1.0)]
    for k in reversed(range(len(spheres))):
        if k not in late:
            sphere(k)
            if k % 5 == 0:
                decoys.append(decoy(2.0 + k))
if doc.get("scene") == "periodic":
    O.periodic = True
    O.cell.hSize = utils.Matrix3(0.02, 0, 0, 0, 0.02, 0, 0, 0, 0.02)
if doc.get("scene") == "clump":
    O.bodies.clump([i for i in tag][:2])
if doc.get("bad"):
    verdicts = []
    for kwargs in doc["bad"]:
        try:
            add_cohesion(**kwargs)
        except CohesionError as err:
            verdicts.append("REFUSED " + str(err))
        else:
            verdicts.append("ACCEPTED")
    print("PROBE_JSON " + json.dumps({"verdicts": verdicts}))
    sys.exit(0)
law = add_cohesion(doc["law"], cohesion_energy_density=2e5, friction=0.5, restitution=0.3,
                   kinematics=doc["kinematics"])


def changes():
    if mode == "ordered":
        return
    it = O.iter
    if it == doc["insert_at"]:  # after the step's NewtonIntegrator: it + 1 steps made
        for k in sorted(late):
            sphere(k, it + 1)
    if it == doc["erase_at"]:
        for d in decoys[:2]:
            O.bodies.erase(d)
        decoys[:2] = []


O.engines = O.engines + [PyRunner(command="changes()", iterPeriod=1)]
sphere_pairs = 0
for step in range(doc["steps"]):
    O.step()
    for inter in O.interactions.all(onlyReal=False):
        a, b = O.bodies[inter.id1], O.bodies[inter.id2]
        if a.shape.__class__.__name__ == "Sphere" and b.shape.__class__.__name__ == "Sphere":
            sphere_pairs += 1
forces = {}
for (i, j), fv in law.pair_forces().items():
    a, b = sorted((tag[i], tag[j]))
    forces[f"{a}-{b}"] = fv
pos = {tag[i]: list(O.bodies[i].state.pos) for i in tag if O.bodies[i] is not None}
print("PROBE_JSON " + json.dumps({"forces": forces, "pos": pos, "sphere_pairs": sphere_pairs,
                                  "stats": law.stats(), "fragments": len(law.fragments())}))
'''


def _spheres() -> tuple[list[list[float]], list[int]]:
    """A 3 x 3 x 3 lattice of touching 1 mm spheres on the floor, and two projectiles."""
    rng = np.random.default_rng(7)
    r = 1.0e-3
    rows = []
    for ix in range(3):
        for iy in range(3):
            for iz in range(3):
                x = np.array([ix, iy, iz]) * 1.96 * r + r + rng.uniform(-2e-5, 2e-5, 3)
                x[2] = iz * 1.96 * r + 0.99 * r
                rows.append([*x, r * (1 + 0.01 * rng.uniform(-1, 1)), 0, 0, 0, 0, 0, 0])
    late = [len(rows), len(rows) + 1]
    rows.append([-2.5e-3, 2.0e-3, 2.0e-3, 0.9e-3, 0.6, 0.0, 0.0, 0.0, 30.0, 0.0])
    rows.append([2.0e-3, 2.0e-3, 7.7e-3, 1.1e-3, 0.0, 0.0, -0.6, 20.0, 0.0, 0.0])
    return rows, late


def _probe(tmp_path: Path, mode: str, *, threads: int = 1, law: str = "sjkr",
           kinematics: str = "liggghts", bad: list[dict] | None = None,
           scene: str = "") -> dict:  # fmt: skip
    work = tmp_path / f"{mode}-{threads}-{law}-{kinematics}-{scene}"
    work.mkdir(exist_ok=True)
    spheres, late = _spheres()
    doc = {"mode": mode, "dt": 2.0e-6, "steps": 1500, "insert_at": 300, "erase_at": 500,
           "spheres": spheres, "late": late, "law": law, "kinematics": kinematics,
           "bad": bad, "scene": scene}  # fmt: skip
    (work / "doc.json").write_text(json.dumps(doc))
    script = work / "probe.py"
    script.write_text(PROBE)
    log = work / "yade.log"
    outcome = run_yade(script, [str(work / "doc.json")], work, log=log, timeout=600,
                       threads=threads)  # fmt: skip
    text = log.read_text(errors="replace")
    assert outcome.returncode == 0, text[-3000:]
    for line in text.splitlines():
        if line.startswith("PROBE_JSON "):
            return json.loads(line.split(" ", 1)[1])
    raise AssertionError(text[-3000:])


_RUNS: dict[tuple, dict] = {}


@pytest.fixture(scope="module")
def probe(tmp_path_factory: pytest.TempPathFactory):
    """_probe, each distinct run once per module (the -j 2 test reuses the scene runs)."""

    def run(mode: str, **kw: object) -> dict:
        key = (mode, *sorted(kw.items()))
        if key not in _RUNS:
            _RUNS[key] = _probe(tmp_path_factory.mktemp("probe"), mode, **kw)  # type: ignore[arg-type]
        return _RUNS[key]

    return run


@pytest.mark.parametrize("kinematics", ["liggghts", "yade"])
def test_inserted_and_erased_spheres_get_the_forces_of_a_scene_built_in_order(
    probe, kinematics: str
) -> None:
    ordered = probe("ordered", kinematics=kinematics)
    shuffled = probe("shuffled", kinematics=kinematics)
    assert ordered["sphere_pairs"] == shuffled["sphere_pairs"] == 0  # YADE pairs no spheres
    assert shuffled["stats"]["refreshes"] >= 3  # install, insertion, erasure
    fa, fb = ordered["forces"], shuffled["forces"]
    assert set(fa) == set(fb) and len(fa) >= 30
    late = [str(k) for k in _spheres()[1]]
    assert any(set(key.split("-")) & set(late) for key in fa)  # the projectiles hit
    scale = max(abs(v[0]) for v in fa.values())
    shear = max(v[1] for v in fa.values())
    assert shear > 1e-3 * scale  # the shear history is exercised
    for key in fa:
        assert fa[key][0] == pytest.approx(fb[key][0], abs=1e-9 * scale), key
        assert fa[key][1] == pytest.approx(fb[key][1], abs=1e-9 * scale), key
    for k, x in ordered["pos"].items():
        assert np.allclose(x, shuffled["pos"][k], rtol=0, atol=1e-12), k


def test_two_threads_give_one_threads_forces(probe) -> None:
    one = probe("shuffled", kinematics="liggghts")
    two = probe("shuffled", kinematics="liggghts", threads=2)
    scale = max(abs(v[0]) for v in one["forces"].values())
    assert set(one["forces"]) == set(two["forces"])
    for key, fv in one["forces"].items():
        assert fv == pytest.approx(two["forces"][key], abs=1e-12 * scale), key


GOOD = {"law": "sjkr", "cohesion_energy_density": 1e5, "friction": 0.5, "restitution": 0.5}
#: (keyword arguments, what the refusal must name)
BAD = [
    ({**GOOD, "law": "jkr"}, "law = 'jkr'"),
    ({**GOOD, "cohesion_energy_density": -1.0}, "cohesion_energy_density = -1.0"),
    ({**GOOD, "restitution": 1.5}, "restitution = 1.5"),
    ({**GOOD, "kinematics": "edem"}, "kinematics = 'edem'"),
    ({**GOOD, "friction_cap": "mu"}, "friction_cap = 'mu'"),
    ({**GOOD, "skin": 0.0}, "skin = 0.0"),
]


def test_bad_parameters_are_refused_by_name(tmp_path: Path) -> None:
    out = _probe(tmp_path, "ordered", bad=[kw for kw, _ in BAD] + [GOOD])
    *refused, accepted = out["verdicts"]
    assert accepted == "ACCEPTED"  # the same scene takes good parameters
    for verdict, (_, named) in zip(refused, BAD, strict=True):
        assert verdict.startswith("REFUSED ") and named in verdict, verdict
        assert "use " in verdict or "give " in verdict, verdict  # the fix


@pytest.mark.parametrize(("scene", "named"), [("periodic", "periodic cells are not supported"),
                                               ("clump", "clumps are not supported")])
def test_unsupported_scenes_are_refused_at_install(tmp_path: Path, scene: str, named: str) -> None:
    (verdict,) = _probe(tmp_path, "ordered", bad=[GOOD], scene=scene)["verdicts"]
    assert verdict.startswith("REFUSED ") and named in verdict, verdict


WALL_PROBE = r'''
import json, sys
from yade import O, utils
from yade import (ForceResetter, InsertionSortCollider, Bo1_Sphere_Aabb, Bo1_Wall_Aabb,
                  Bo1_Facet_Aabb, Bo1_Box_Aabb, InteractionLoop, Ig2_Sphere_Sphere_ScGeom,
                  Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin,
                  NewtonIntegrator, FrictMat)
from comparison.yade.script import add_cohesion

out = {}
r = 1e-3
for kind in ("Wall", "Facet", "Box"):
    for wall_cohesion in (False, True):
        O.reset()
        O.materials.append(FrictMat(young=1e7, poisson=0.3, density=2500, frictionAngle=0.4))
        if kind == "Wall":
            O.bodies.append(utils.wall((0, 0, 0), axis=2))
        elif kind == "Facet":
            O.bodies.append(utils.facet(((-0.01, -0.01, 0), (0.01, -0.01, 0), (0, 0.01, 0)),
                                        fixed=True))
        else:
            O.bodies.append(utils.box((0, 0, -0.001), (0.01, 0.01, 0.001), fixed=True))
        s = O.bodies.append(utils.sphere((0, 0, r), r))
        O.engines = [ForceResetter(),
                     InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb(), Bo1_Facet_Aabb(),
                                            Bo1_Box_Aabb()], verletDist=-0.3),
                     InteractionLoop([Ig2_Sphere_Sphere_ScGeom()],
                                     [Ip2_FrictMat_FrictMat_MindlinPhys()],
                                     [Law2_ScGeom_MindlinPhys_Mindlin()]),
                     NewtonIntegrator(damping=0.3, gravity=(0, 0, -9.81))]
        O.dt = 2e-6
        law = add_cohesion("sjkr2", cohesion_energy_density=3e5, friction=0.5,
                           restitution=0.3, wall_cohesion=wall_cohesion)
        O.run(20000, True)
        i = O.interactions.withBody(s)[0]
        out[f"{kind}-{wall_cohesion}"] = {
            "delta": i.geom.penetrationDepth, "fn": i.phys.normalForce.norm(),
            "weight": O.bodies[s].state.mass * 9.81, "contacts": law.wall_contacts}
print("PROBE_JSON " + json.dumps(out))
'''


@pytest.fixture(scope="module")
def at_rest(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A sphere at rest on a Wall, a Facet and a Box, without and with wall cohesion."""
    work = tmp_path_factory.mktemp("walls")
    (work / "probe.py").write_text(WALL_PROBE)
    log = work / "yade.log"
    outcome = run_yade(work / "probe.py", [], work, log=log, timeout=900)
    text = log.read_text(errors="replace")
    assert outcome.returncode == 0, text[-3000:]
    line = next(ln for ln in text.splitlines() if ln.startswith("PROBE_JSON "))
    return json.loads(line.split(" ", 1)[1])


@pytest.mark.parametrize("kind", ["Wall", "Facet", "Box"])
def test_wall_cohesion_on_yades_own_walls(at_rest: dict, kind: str) -> None:
    """At rest on a Wall, Facet or Box, YADE's Hertz force carries the weight plus k A(δ)."""
    from comparison import laws

    plain, coh = at_rest[f"{kind}-False"], at_rest[f"{kind}-True"]
    assert plain["fn"] == pytest.approx(plain["weight"], rel=1e-3)
    assert plain["contacts"] == 0 and coh["contacts"] == 1
    f_coh = float(laws.cohesion_force("sjkr2", 3e5, coh["delta"], 1e-3))
    assert f_coh > 2 * coh["weight"]  # the cohesion is felt
    assert coh["fn"] == pytest.approx(coh["weight"] + f_coh, rel=1e-3), coh
    assert coh["delta"] > plain["delta"]
