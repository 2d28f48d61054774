"""A cohesive agglomerate dropped on a plate: how many fragments does it break into?

    PYTHONPATH=/path/to/this/repository yade -n -x examples/agglomerate_drop.py [--tiny]
        [--law sjkr|sjkr2|sjkr2_paper|linear|none] [--k 4e5] [--speed 1.0]
        [--setup setup.json] [--out end.json]

A ball of about 250 spheres (1 mm, face-centred cubic, neighbours at the law's equilibrium
overlap) falls at 3 m/s onto a plate of two YADE facets and is run for 10 ms. The law acts
between the spheres (``comparison.yade.script.add_cohesion``); the plate has YADE's own
Hertz-Mindlin. It prints the fragments, largest first; ``--out`` writes the spheres' final
positions and radii as JSON. ``--tiny`` is the test's version (about 40 spheres, 4 ms).
The same drop runs in LIGGGHTS from the same particles through
``comparison.scenes.agglomerate.run_liggghts`` (docs: "The laws in your own YADE script").
"""

import argparse
import json
import math
import sys
import time

from yade import (
    Bo1_Facet_Aabb,
    Bo1_Sphere_Aabb,
    ForceResetter,
    FrictMat,
    Ig2_Facet_Sphere_ScGeom,
    Ig2_Sphere_Sphere_ScGeom,
    InsertionSortCollider,
    InteractionLoop,
    Ip2_FrictMat_FrictMat_MindlinPhys,
    Law2_ScGeom_MindlinPhys_Mindlin,
    NewtonIntegrator,
    O,
    utils,
)

from comparison.scenes.agglomerate import Agglomerate
from comparison.yade.script import add_cohesion

parser = argparse.ArgumentParser(prog="agglomerate_drop.py")
parser.add_argument("--tiny", action="store_true", help="the test's version")
parser.add_argument("--law", default=None)
parser.add_argument("--k", type=float, default=None, help="cohesion energy density [J/m^3]")
parser.add_argument("--speed", type=float, default=None, help="impact speed [m/s]")
parser.add_argument("--setup", default=None, help="an Agglomerate as JSON (the harness)")
parser.add_argument("--out", default=None, help="write the final spheres here (JSON)")
args = parser.parse_args(sys.argv[1:])

setup = Agglomerate.from_json(open(args.setup).read()) if args.setup else Agglomerate()
if args.tiny:
    setup = setup.tiny()
changes = {"law": args.law, "cohesion_energy_density": args.k, "impact_speed": args.speed}
setup = Agglomerate(**{**json.loads(setup.to_json()),
                       **{k: v for k, v in changes.items() if v is not None}})

# the scene: plain YADE
mu = math.atan(setup.friction)
grain = O.materials.append(FrictMat(young=setup.young, poisson=setup.poisson,
                                    density=setup.density, frictionAngle=mu))
steel = O.materials.append(FrictMat(young=setup.plate_young, poisson=setup.plate_poisson,
                                    density=8000.0, frictionAngle=mu))
h = setup.plate_half_size()
for tri in (((-h, -h, 0), (h, -h, 0), (h, h, 0)), ((-h, -h, 0), (h, h, 0), (-h, h, 0))):
    O.bodies.append(utils.facet(tri, material=steel, fixed=True))
ids = []
for x, y, z, r in setup.particles():
    b = utils.sphere((x, y, z), r, material=grain)
    b.state.vel = (0.0, 0.0, -setup.impact_speed)
    ids.append(O.bodies.append(b))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=-0.2),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom(hertzian=True)],
                    [Ip2_FrictMat_FrictMat_MindlinPhys()], [Law2_ScGeom_MindlinPhys_Mindlin()]),
    NewtonIntegrator(damping=0.0, gravity=(0, 0, -setup.gravity)),
]
O.dt = setup.dt

# the law: one call
law = add_cohesion(setup.law, cohesion_energy_density=setup.cohesion_energy_density,
                   friction=setup.friction, restitution=setup.restitution)

t0 = time.time()
O.run(setup.steps, True)
wall = time.time() - t0

fragments = law.fragments()
sizes = [len(f) for f in fragments]
print(f"agglomerate drop: law {setup.law}, k = {setup.cohesion_energy_density:g} J/m^3, "
      f"{len(ids)} spheres at {setup.impact_speed:g} m/s, {setup.steps} steps in {wall:.1f} s")
print(f"fragments: {len(sizes)}; largest {sizes[0]} spheres ({sizes[0] / len(ids):.0%}); "
      f"single spheres {sizes.count(1)}")
print("sizes:", " ".join(map(str, sizes)))
if args.out:
    spheres = [[*O.bodies[i].state.pos, O.bodies[i].shape.radius] for i in ids]
    with open(args.out, "w") as f:
        json.dump({"spheres": spheres, "fragment_sizes": sizes, "stats": law.stats()}, f)
