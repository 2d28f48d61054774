"""A rotating drum a third full of cohesive spheres: what is the dynamic angle of repose?

    PYTHONPATH=/path/to/this/repository yade -n -x examples/rotating_drum.py [--tiny]
        [--law sjkr|sjkr2|sjkr2_paper|linear|none] [--k 2e4] [--out end.json]

A drum of YADE facets (40 mm across, 8 mm long, closed at both ends) turns about its
axis (y) at 7 rad/s after the spheres (1 mm ± 10 %) have settled for 0.1 s. The law acts
between the spheres (``comparison.yade.script.add_cohesion``); the drum's facets have
YADE's own Hertz-Mindlin and are turned by a ``RotationEngine``. After a third of a turn
it prints the free surface's angle (``comparison.scenes.heap.surface_angle``).
``--tiny`` is the test's version (24 mm across, about 100 spheres).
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
    RotationEngine,
    geom,
    utils,
)

from comparison.scenes.heap import Drum, surface_angle
from comparison.yade.script import add_cohesion

parser = argparse.ArgumentParser(prog="rotating_drum.py")
parser.add_argument("--tiny", action="store_true", help="the test's version")
parser.add_argument("--law", default=None)
parser.add_argument("--k", type=float, default=None, help="cohesion energy density [J/m^3]")
parser.add_argument("--out", default=None, help="write the final spheres here (JSON)")
args = parser.parse_args(sys.argv[1:])
setup = Drum().tiny() if args.tiny else Drum()
if args.law is not None:
    setup = Drum(**{**setup.__dict__, "law": args.law})
if args.k is not None:
    setup = Drum(**{**setup.__dict__, "cohesion_energy_density": args.k})

mu = math.atan(setup.friction)
grain = O.materials.append(FrictMat(young=setup.young, poisson=setup.poisson,
                                    density=setup.density, frictionAngle=mu))
steel = O.materials.append(FrictMat(young=10 * setup.young, poisson=0.3, density=8000.0,
                                    frictionAngle=mu))
drum = O.bodies.append(geom.facetCylinder((0, 0, 0), setup.drum_radius, setup.drum_length,
                                          orientation=utils.Quaternion((1, 0, 0), math.pi / 2),
                                          segmentsNumber=32, wallMask=7, material=steel,
                                          fixed=True))
ids = [O.bodies.append(utils.sphere((x, y, z), r, material=grain))
       for x, y, z, r in setup.particles()]
spin = RotationEngine(ids=drum, rotationAxis=(0, 1, 0), rotateAroundZero=True,
                      zeroPoint=(0, 0, 0), angularVelocity=0.0)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=0.2 * setup.radius),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom(hertzian=True)],
                    [Ip2_FrictMat_FrictMat_MindlinPhys()], [Law2_ScGeom_MindlinPhys_Mindlin()]),
    spin,
    NewtonIntegrator(damping=0.0, gravity=(0, 0, -9.81)),
]
O.dt = setup.dt

law = add_cohesion(setup.law, cohesion_energy_density=setup.cohesion_energy_density,
                   friction=setup.friction, restitution=setup.restitution)

t0 = time.time()
O.run(setup.settle_steps, True)
spin.angularVelocity = setup.angular_velocity
O.run(setup.turn_steps, True)
wall = time.time() - t0
pos = [list(O.bodies[i].state.pos) for i in ids]
radii = [O.bodies[i].shape.radius for i in ids]
angle = surface_angle(pos, radii, drum_radius=setup.drum_radius)
print(f"rotating drum: law {setup.law}, k = {setup.cohesion_energy_density:g} J/m^3, "
      f"{len(ids)} spheres at {setup.angular_velocity:g} rad/s, {setup.steps} steps in "
      f"{wall:.1f} s")
print(f"dynamic angle of repose {angle:.1f} deg")
if args.out:
    with open(args.out, "w") as f:
        json.dump({"spheres": [[*p, r] for p, r in zip(pos, radii, strict=True)], "angle": angle,
                   "stats": law.stats()}, f)
