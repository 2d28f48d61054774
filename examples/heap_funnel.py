"""A cohesive heap poured through a funnel: what is its angle of repose?

    PYTHONPATH=/path/to/this/repository yade -n -x examples/heap_funnel.py [--tiny]
        [--law sjkr|sjkr2|sjkr2_paper|linear|none] [--k 2e4] [--out end.json]

Batches of 4 spheres (1 mm ± 10 %) appear above a conical funnel of YADE facets every
500 steps, 360 in all, fall through it onto a round plate 30 mm across, roughened by a
layer of fixed spheres, and pile up; those that roll off the plate are erased once they
have fallen 10 mm below it. The law acts between the spheres
(``comparison.yade.script.add_cohesion``), inserted and erased while it runs; the funnel
and the plate have YADE's own Hertz-Mindlin. It prints the heap's angle of repose
(``comparison.scenes.heap.repose_angle``) and the counts; ``--tiny`` is the test's
version (60 spheres on a plate 16 mm across).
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
    PyRunner,
    geom,
    utils,
)

from comparison.scenes.heap import Heap, repose_angle
from comparison.yade.script import add_cohesion

parser = argparse.ArgumentParser(prog="heap_funnel.py")
parser.add_argument("--tiny", action="store_true", help="the test's version")
parser.add_argument("--law", default=None)
parser.add_argument("--k", type=float, default=None, help="cohesion energy density [J/m^3]")
parser.add_argument("--out", default=None, help="write the final spheres here (JSON)")
args = parser.parse_args(sys.argv[1:])
setup = Heap().tiny() if args.tiny else Heap()
if args.law is not None:
    setup = Heap(**{**setup.__dict__, "law": args.law})
if args.k is not None:
    setup = Heap(**{**setup.__dict__, "cohesion_energy_density": args.k})

mu = math.atan(setup.friction)
grain = O.materials.append(FrictMat(young=setup.young, poisson=setup.poisson,
                                    density=setup.density, frictionAngle=mu))
steel = O.materials.append(FrictMat(young=10 * setup.young, poisson=0.3, density=8000.0,
                                    frictionAngle=mu))
# the plate: a 24-sided disc of facets at z = 0; the funnel: a cone's side
O.bodies.append(geom.facetCylinder((0, 0, -0.001), setup.plate_radius, 0.002, wallMask=1,
                                   segmentsNumber=24, material=steel, fixed=True))
# a rough floor: one layer of fixed spheres on the plate (spheres roll off a smooth one)
for x, y in setup.floor_positions():
    O.bodies.append(utils.sphere((x, y, setup.radius), setup.radius, material=grain, fixed=True))
outlet, mouth = setup.funnel_outlet_radius, setup.funnel_top_radius
O.bodies.append(geom.facetCone((0, 0, setup.outlet_height + setup.funnel_height / 2), mouth,
                               outlet, setup.funnel_height, wallMask=4, segmentsNumber=16,
                               material=steel, fixed=True))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=0.2 * setup.radius),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom(hertzian=True)],
                    [Ip2_FrictMat_FrictMat_MindlinPhys()], [Law2_ScGeom_MindlinPhys_Mindlin()]),
    NewtonIntegrator(damping=0.0, gravity=(0, 0, -9.81)),
]
O.dt = setup.dt

law = add_cohesion(setup.law, cohesion_energy_density=setup.cohesion_energy_density,
                   friction=setup.friction, restitution=setup.restitution)

counts = {"inserted": 0, "erased": 0}
live = []


def pour() -> None:
    """Insert the next batch; erase the spheres that fell off the plate."""
    k = O.iter // setup.insert_every
    if O.iter % setup.insert_every == 0 and k < setup.batches:
        for (x, y, z), r in zip(setup.batch_positions(k), setup.batch_radii(k), strict=True):
            b = utils.sphere((x, y, z), r, material=grain)
            b.state.vel = (0, 0, -0.5)
            live.append(O.bodies.append(b))
            counts["inserted"] += 1
    if O.iter % 100 == 0:
        for i in [i for i in live if O.bodies[i].state.pos[2] < setup.erase_below]:
            O.bodies.erase(i)
            live.remove(i)
            counts["erased"] += 1


O.engines = [*O.engines, PyRunner(command="pour()", iterPeriod=1, initRun=True)]
t0 = time.time()
O.run(setup.steps, True)
wall = time.time() - t0
pos = [list(O.bodies[i].state.pos) for i in live]
radii = [O.bodies[i].shape.radius for i in live]
angle = repose_angle(pos, radii, plate_radius=setup.plate_radius, floor=2 * setup.radius,
                     below=setup.outlet_height)
on_plate = sum(1 for p in pos if p[2] > 0)  # on the floor spheres or the plate
print(f"heap: law {setup.law}, k = {setup.cohesion_energy_density:g} J/m^3, "
      f"{setup.steps} steps in {wall:.1f} s")
print(f"spheres inserted {counts['inserted']}, erased {counts['erased']}, on the plate "
      f"{on_plate}; angle of repose {angle:.1f} deg")
if args.out:
    with open(args.out, "w") as f:
        spheres = [[*p, r] for p, r in zip(pos, radii, strict=True)]
        json.dump({"spheres": spheres, "angle": angle, **counts, "on_plate": on_plate,
                   "stats": law.stats()}, f)
