"""The YADE engines and materials of a run with a :class:`~comparison.yade.model.ContactModel`.

:func:`install` builds the engine list (the callback's place in it:
``docs/yade-cohesion.md``); ``yade`` is imported inside the functions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from comparison.yade import walls as walls_mod
from comparison.yade.callback import CohesionCallback
from comparison.yade.model import ContactModel

#: The mask bit of spheres whose contacts the callback computes: it is in the
#: collider's ``avoidSelfInteractionMask``, so YADE never pairs two of them.
CALLBACK_PAIRS_BIT = 0b100
#: The mask of facets whose contacts the callback computes (``facet_ids`` with a
#: callback): their only bit, which no sphere has, so the collider never pairs them with
#: a sphere; it is in ``avoidSelfInteractionMask`` too, so never with each other either.
CALLBACK_FACET_MASK = 0b1000


def frict_mat(
    model: ContactModel,
    young: float,
    poisson: float,
    density: float,
    *,
    wall: bool,
    label: str = "",
) -> Any:
    """A ``FrictMat`` with the friction angle the model needs (``docs/yade-cohesion.md``)."""
    from yade import FrictMat

    return FrictMat(
        young=young,
        poisson=poisson,
        density=density,
        frictionAngle=model.friction_angle(wall=wall),
        label=label,
    )


def set_friction_angles(
    model: ContactModel, particle_materials: Sequence[Any], wall_materials: Sequence[Any] = ()
) -> int:
    """Give the materials and every existing interaction the friction ``model`` needs.

    For switching models mid-run (e.g. a bed packed without cohesion, then the
    law switched on): YADE stores tan(phi) in each interaction when it is
    created (the smaller angle of the two materials), so existing contacts are
    updated here. Returns the number of interactions updated.
    """
    from yade import O

    for m in particle_materials:
        m.frictionAngle = model.friction_angle(wall=False)
    for m in wall_materials:
        m.frictionAngle = model.friction_angle(wall=True)
    count = 0
    for inter in O.interactions:
        a = O.bodies[inter.id1].material.frictionAngle
        b = O.bodies[inter.id2].material.frictionAngle
        inter.phys.tangensOfFrictionAngle = math.tan(min(a, b))
        count += 1
    return count


def interaction_loop(model: ContactModel) -> Any:
    """The InteractionLoop: sphere–sphere and sphere–facet Hertz–Mindlin.

    ``avoidGranularRatcheting=False`` gives LIGGGHTS's kinematics: YADE's default
    (True) scales the sliding velocity from translation by (r1+r2)/(r1+r2-δ) and
    takes the full radius as the spins' lever, which makes the tangential spring
    and the shear damping 10–25 % stiffer at the overlaps of a compacted bed
    (δ/R ≈ 0.2–0.4); with False both use the lever r − δ/2, as LIGGGHTS's
    ``surface_model_default`` does, and the factor 1.
    """
    from yade import (
        Ig2_Facet_Sphere_ScGeom,
        Ig2_Sphere_Sphere_ScGeom,
        InteractionLoop,
        Ip2_FrictMat_FrictMat_MindlinPhys,
        Law2_ScGeom_MindlinPhys_Mindlin,
    )

    beta = model.beta
    return InteractionLoop(
        [
            Ig2_Sphere_Sphere_ScGeom(avoidGranularRatcheting=False),
            Ig2_Facet_Sphere_ScGeom(hertzian=True),
        ],
        [Ip2_FrictMat_FrictMat_MindlinPhys(betan=beta, betas=beta)],
        [Law2_ScGeom_MindlinPhys_Mindlin()],
    )


def install(
    model: ContactModel,
    radii: Sequence[float],
    *,
    facet_ids: Sequence[int] = (),
    rigid_groups: Sequence[Sequence[int]] = (),
    gravity: Sequence[float] = (0.0, 0.0, 0.0),
    extra_engines: Sequence[Any] = (),
    skin: float | None = None,
    name: str = "_cohesion_callback",
    verlet_dist: float = -0.5,
    mesh_walls: Sequence[tuple[walls_mod.MeshWall, int | None]] = (),
    avoid_mask: int = 0,
) -> tuple[list[Any], CohesionCallback | None]:
    """The engine list of a run, and its callback (None for plain Hertz–Mindlin).

    ``radii[i]`` is the radius of sphere body ``i`` (the spheres are bodies
    ``0 .. n-1`` and must exist already); ``facet_ids`` are the wall facets
    whose contacts the callback computes when there is one (it gives them
    :data:`CALLBACK_FACET_MASK`; without a callback YADE computes them and their masks
    are left as the caller set them: set them again before switching back to plain
    Hertz–Mindlin); ``rigid_groups`` lists facets that always move together (a
    punch, the die). ``extra_engines`` go
    after the callback, before the NewtonIntegrator (a recorder there sees the
    complete force). ``mesh_walls`` are walls whose contacts the callback computes
    as LIGGGHTS's meshes (:mod:`comparison.yade.walls`), each with the id of a
    facet body it moves with (None: fixed); their YADE facets must not interact.
    The callback is registered as ``__main__.<name>`` for its PyRunner. Assign the
    list to ``O.engines``; set ``O.dt`` yourself. To switch models mid-run call this
    again and :func:`set_friction_angles`.

    With a callback the spheres get :data:`CALLBACK_PAIRS_BIT` in their mask and the
    collider avoids pairs of them (``avoid_mask`` is the rest of its
    ``avoidSelfInteractionMask``): every sphere–sphere contact is the callback's. The
    sphere–sphere and sphere–facet interactions YADE holds from before (a bed packed
    with plain Hertz–Mindlin) are handed over with their shear history and erased.
    """
    from yade import (
        Bo1_Facet_Aabb,
        Bo1_Sphere_Aabb,
        ForceResetter,
        InsertionSortCollider,
        NewtonIntegrator,
        O,
        PyRunner,
    )

    import __main__

    collider = InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=verlet_dist)
    engines: list[Any] = [ForceResetter(), collider, interaction_loop(model)]
    callback = None
    owned = bool(model.needs_callback or mesh_walls)
    n = len(radii)
    for i in range(n):
        b = O.bodies[i]
        b.mask = (b.mask | CALLBACK_PAIRS_BIT) if owned else (b.mask & ~CALLBACK_PAIRS_BIT)
        b.mask &= ~CALLBACK_FACET_MASK
    facet_bit = CALLBACK_FACET_MASK if owned and facet_ids else 0
    if facet_bit:  # the callback computes the sphere–facet contacts too
        for f in facet_ids:
            O.bodies[f].mask = CALLBACK_FACET_MASK
    collider.avoidSelfInteractionMask = (
        avoid_mask | (CALLBACK_PAIRS_BIT if owned else 0) | facet_bit
    )
    if owned:
        callback = CohesionCallback(
            model,
            radii,
            facet_ids=facet_ids,
            rigid_groups=rigid_groups,
            skin=skin,
            mesh_walls=mesh_walls,
        )
        callback.adopt_interactions()
        setattr(__main__, name, callback)
        engines.append(PyRunner(command=f"{name}()", iterPeriod=1, initRun=True, label="cohesion"))
    engines.extend(extra_engines)
    engines.append(NewtonIntegrator(damping=0.0, gravity=tuple(gravity), label="newton"))
    return engines, callback
