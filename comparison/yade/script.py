"""The cohesion laws in your own YADE script: one import, one call.

::

    from comparison.yade.script import add_cohesion
    law = add_cohesion("sjkr", cohesion_energy_density=3e6, friction=0.5, restitution=0.2)

:func:`add_cohesion` puts the compiled sphere–sphere pass of the harness
(:class:`comparison.yade.callback.CohesionCallback`: Hertz–Mindlin, one of the laws of
:mod:`comparison.laws`, its friction cap, the shear history of the kinematics chosen) into
the scene's engines. Spheres may have any body ids and may be inserted (``O.bodies.append``,
``insertAtId``, a YADE factory engine) or erased (``O.bodies.erase``) while it runs; their
pairs keep their history across the changes. ``Facet``, ``Wall`` and ``Box`` bodies keep
YADE's own Hertz–Mindlin, with the law's cohesion on them as an option
(``wall_cohesion``). Clumps, periodic cells and engines that erase bodies from C++
(``DomainLimiter``) are refused when it is installed. Guide: ``docs/how-to/yade-script.md``.

Runs inside ``yade``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from comparison import laws
from comparison.yade.model import ContactModel

#: The two kinematics: LIGGGHTS's (the studies' defaults: its shear history, the normal
#: force unclipped, levers r − δ/2) or YADE's own Mindlin (a sum of shear increments,
#: the normal force clipped at 0, YADE's default ``Ig2_Sphere_Sphere_ScGeom``).
KINEMATICS = ("liggghts", "yade")
#: The shapes the engine leaves to YADE's own Hertz–Mindlin (and gives cohesion with
#: ``wall_cohesion``).
WALL_SHAPES = ("Facet", "Wall", "Box")
#: Engines that erase bodies from C++, which the engine would not see.
ERASING_ENGINES = ("DomainLimiter",)


class CohesionError(ValueError):
    """A bad parameter, or a scene the engine does not support; the message says the fix."""


# ------------------------------------------------------------------ body changes

#: Every body id inserted or erased through ``O.bodies`` since the patch (a log the
#: engines read from their own cursor), and whether the container was cleared.
_CHANGES: list[int] = []
_PATCHED = False


def _patch_body_container(bodies: Any) -> None:
    """Log the ids that ``O.bodies.erase``, ``insertAtId`` and ``clear`` touch (once)."""
    global _PATCHED
    if _PATCHED:
        return
    cls = type(bodies)

    def logged(name: str) -> Callable[..., Any]:
        original = getattr(cls, name)

        def method(self: Any, *args: Any, **kwargs: Any) -> Any:
            if name == "clear":
                _CHANGES.append(-1)
            elif name == "erase" and args:
                _CHANGES.append(int(args[0]))
            elif name == "insertAtId" and len(args) > 1:
                _CHANGES.append(int(args[1]))
            return original(self, *args, **kwargs)

        method.__doc__ = original.__doc__
        return method

    for name in ("erase", "insertAtId", "clear"):
        setattr(cls, name, logged(name))
    _PATCHED = True


# ------------------------------------------------------------------ parameters


def _check(name: str, value: Any, ok: bool, fix: str) -> None:
    if not ok:
        raise CohesionError(f"add_cohesion: {name} = {value!r}: {fix}")


def _model(
    law: str,
    cohesion_energy_density: float,
    friction: float,
    restitution: float,
    friction_cap: str | None,
    kinematics: str,
) -> ContactModel:
    _check("law", law, law in laws.LAW_NAMES, f"use one of {', '.join(laws.LAW_NAMES)}")
    _check("friction_cap", friction_cap, friction_cap is None or friction_cap in laws.CAP_NAMES,
           f"use None (the law's default) or one of {', '.join(laws.CAP_NAMES)}")  # fmt: skip
    _check("kinematics", kinematics, kinematics in KINEMATICS,
           f"use one of {', '.join(KINEMATICS)}")  # fmt: skip
    for name, value in (("cohesion_energy_density", cohesion_energy_density),
                        ("friction", friction)):  # fmt: skip
        _check(name, value, isinstance(value, int | float) and math.isfinite(value)
               and value >= 0.0, "give a finite number >= 0 (SI: J/m^3 for the energy "
               "density, tan(phi) for the friction)")  # fmt: skip
    _check("restitution", restitution, isinstance(restitution, int | float)
           and 0.0 < restitution <= 1.0, "give a coefficient of restitution in (0, 1]")  # fmt: skip
    native = kinematics == "yade"
    return ContactModel(
        law=law,
        cohesion_energy_density=float(cohesion_energy_density),
        friction=float(friction),
        restitution=float(restitution),
        friction_cap=friction_cap,
        unclip_normal=not native,
        secant_shear=not native,
        ratcheting=native,
    )


# ------------------------------------------------------------------ the engine


@dataclass
class _Scene:
    """Where the engine sits in ``O.engines``."""

    collider: int
    loop: int
    newton: int


def _find_engines(engines: list[Any]) -> _Scene:
    names = [e.__class__.__name__ for e in engines]
    for bad in ERASING_ENGINES:
        if bad in names:
            raise CohesionError(
                f"add_cohesion: O.engines has a {bad}, which erases bodies unseen by the "
                "engine; erase them with O.bodies.erase in a PyRunner instead"
            )
    where = {}
    for want in ("InsertionSortCollider", "InteractionLoop", "NewtonIntegrator"):
        if want not in names:
            raise CohesionError(
                f"add_cohesion: O.engines has no {want}; build the usual list "
                "[ForceResetter(), InsertionSortCollider(...), InteractionLoop(...), "
                "NewtonIntegrator(...)] first"
            )
        where[want] = names.index(want)
    if not where["InsertionSortCollider"] < where["InteractionLoop"] < where["NewtonIntegrator"]:
        raise CohesionError("add_cohesion: O.engines must run the collider, the "
                            "InteractionLoop and the NewtonIntegrator in that order")  # fmt: skip
    return _Scene(where["InsertionSortCollider"], where["InteractionLoop"],
                  where["NewtonIntegrator"])  # fmt: skip


class CohesionEngine:
    """The law in a scene: the compiled sphere–sphere pass and its bookkeeping.

    Made by :func:`add_cohesion`; two ``PyRunner`` engines call it each step: :meth:`pre`
    before the collider (new spheres get the mask bit, so YADE never pairs them) and
    :meth:`step` after the InteractionLoop (the pass, then one ``addF``/``addT`` per body).
    """

    def __init__(self, model: ContactModel, kinematics: str, bit: int, wall_k: float,
                 skin: float | None) -> None:  # fmt: skip
        from yade import O

        self.O = O
        self.model = model
        self.kinematics = kinematics
        self.bit = int(bit)
        self.wall_k = float(wall_k)
        self._skin = skin
        self.callback: Any = None
        self.sphere_ids: list[int] = []
        self._size = -1
        self._cursor = len(_CHANGES)
        self._masked = 0
        self.refreshes = 0
        self.wall_contacts = 0

    # ------------------------------------------------------ bodies

    def _is_sphere(self, b: Any) -> bool:
        if b is None or b.shape.__class__.__name__ != "Sphere":
            return False
        if b.isClump or b.isClumpMember:
            raise CohesionError(f"add_cohesion: body {b.id} is in a clump; clumps are not "
                                "supported (use spheres)")  # fmt: skip
        return True

    def _mask_new(self) -> None:
        """Give spheres appended since the last look the bit; strip it from other bodies."""
        bodies = self.O.bodies
        size = len(bodies)
        for i in range(self._masked, size):
            b = bodies[i]
            if b is None:
                continue
            if self._is_sphere(b):
                b.mask |= self.bit
            else:
                b.mask &= ~self.bit
        for i in _CHANGES[self._cursor :]:
            if 0 <= i < size and (b := bodies[i]) is not None and self._is_sphere(b):
                b.mask |= self.bit
        self._masked = size

    def pre(self) -> None:
        """Before the collider: mask the spheres inserted since the last step."""
        if len(self.O.bodies) != self._masked or len(_CHANGES) != self._cursor:
            self._mask_new()

    def _rescan(self, *, adopt: bool = False) -> None:
        """The sphere ids read again; ``adopt``: take over YADE's sphere interactions (at
        install only: it erases every potential interaction, which only a fresh collider
        makes again)."""
        bodies = self.O.bodies
        ids = [b.id for b in bodies if self._is_sphere(b)]
        self._size = len(bodies)
        self._cursor = len(_CHANGES)
        self.sphere_ids = ids
        if not ids:
            self.callback = None
            return
        radii = [bodies[i].shape.radius for i in ids]
        if self.callback is None:
            from comparison.yade.callback import CohesionCallback

            self.callback = CohesionCallback(self.model, radii, sphere_ids=ids, skin=self._skin)
            if adopt:
                self.callback.adopt_interactions()
        else:
            self.callback.refresh(ids, radii)
        self.refreshes += 1

    def step(self) -> None:
        """After the InteractionLoop: the pass over the sphere pairs, the wall cohesion."""
        if len(self.O.bodies) != self._size or len(_CHANGES) != self._cursor:
            self._mask_new()
            self._rescan()
        if self.callback is not None:
            self.callback()
        if self.wall_k > 0.0:
            self._wall_cohesion()

    def _wall_cohesion(self) -> None:
        """k A(δ) on every real sphere–wall contact of YADE's (its geometry, read per contact)."""
        bodies = self.O.bodies
        rows = []
        for inter in self.O.interactions:
            b1, b2 = bodies[inter.id1], bodies[inter.id2]
            # n points from id1 to id2: the cohesion pulls the sphere along -n when it is
            # id2 (YADE's wall, facet and box functors make the wall id1), along n if id1
            if b1.shape.__class__.__name__ == "Sphere":
                sphere, wall, sign = b1, b2, 1.0
            else:
                sphere, wall, sign = b2, b1, -1.0
            if wall.shape.__class__.__name__ not in WALL_SHAPES:
                continue
            g = inter.geom
            n, c, w = g.normal, g.contactPoint, wall.state.pos
            rows.append((sphere.id, wall.id, g.penetrationDepth, sphere.shape.radius, sign,
                         n[0], n[1], n[2], c[0] - w[0], c[1] - w[1], c[2] - w[2]))  # fmt: skip
        self.wall_contacts = len(rows)
        if not rows:
            return
        a = np.asarray(rows, dtype=float)
        f = self.wall_k * np.asarray(laws.cohesion_area(self.model.law, a[:, 2], a[:, 3]))
        fs = (f * a[:, 4])[:, None] * a[:, 5:8]
        forces = self.O.forces
        for k in range(a.shape[0]):
            s, w = int(a[k, 0]), int(a[k, 1])
            fv = fs[k]
            forces.addF(s, tuple(fv))
            forces.addF(w, tuple(-fv))
            forces.addT(w, tuple(np.cross(a[k, 8:11], -fv)))

    # ------------------------------------------------------ what it measures

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(id_i, id_j, overlap) of the sphere pairs in contact at the last step (body ids)."""
        if self.callback is None:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        si, sj, d = self.callback.contacts()
        ids = self.callback.sphere_ids
        return ids[si], ids[sj], d

    def pair_forces(self) -> dict[tuple[int, int], tuple[float, float]]:
        """{(id_i, id_j): (normal force, |shear force|)} of the pairs in contact (N)."""
        if self.callback is None:
            return {}
        h = self.callback.history
        ids = self.callback.sphere_ids
        pairs = self.callback.pairs
        live = np.flatnonzero(h.live)
        return {(int(ids[pairs.pi[k]]), int(ids[pairs.pj[k]])): (float(h.out[k, 0]),
                float(h.out[k, 3])) for k in live}  # fmt: skip

    def fragments(self) -> list[list[int]]:
        """The spheres' clusters over the contacts of the last step, largest first (body
        ids; a sphere touching no other is a cluster of one)."""
        return clusters(self.sphere_ids, *self.contacts()[:2])

    def stats(self) -> dict[str, Any]:
        """The pass's cost and counts (:meth:`CohesionCallback.stats`) and the engine's."""
        out = self.callback.stats() if self.callback is not None else {}
        return {**out, "spheres": len(self.sphere_ids), "refreshes": self.refreshes,
                "wall_cohesion_contacts_last": self.wall_contacts,
                "kinematics": self.kinematics}  # fmt: skip


def clusters(ids: list[int] | np.ndarray, i: np.ndarray, j: np.ndarray) -> list[list[int]]:
    """The connected sets of ``ids`` over the edges (i, j) (body ids), largest first."""
    from comparison.measure import network

    ids = np.asarray(ids, dtype=np.int64)
    slot = np.full(int(ids.max()) + 1 if ids.size else 0, -1, dtype=np.int64)
    slot[ids] = np.arange(ids.size)
    label = network.components(ids.size, slot[np.asarray(i, np.int64)],
                               slot[np.asarray(j, np.int64)])  # fmt: skip
    groups: dict[int, list[int]] = {}
    for body, lab in zip(ids.tolist(), label.tolist(), strict=True):
        groups.setdefault(lab, []).append(body)
    return sorted(groups.values(), key=lambda g: (-len(g), g[0]))


def add_cohesion(
    law: str,
    *,
    cohesion_energy_density: float,
    friction: float,
    restitution: float,
    friction_cap: str | None = None,
    kinematics: str = "liggghts",
    wall_cohesion: bool = False,
    wall_cohesion_energy_density: float | None = None,
    skin: float | None = None,
    label: str = "cohesion",
) -> CohesionEngine:
    """Add ``law`` to the engines of the current YADE scene (``O.engines``) and return it.

    Parameters (SI, the names of :mod:`comparison.laws`)
    ----------
    law:
        ``none``, ``sjkr``, ``sjkr2``, ``sjkr2_paper`` or ``linear``.
    cohesion_energy_density:
        k of F = k A between two spheres [J/m³].
    friction:
        μ of sphere–sphere contacts (sphere–wall ones keep the materials' angle, as YADE).
    restitution:
        e of every contact: YADE's ``betan = betas`` from :func:`comparison.laws.yade_beta`.
    friction_cap:
        ``hertz`` (μ F_n) or ``hertz_minus_cohesion`` (μ (F_n − F_coh)); None: the law's.
    kinematics:
        ``liggghts`` (default: LIGGGHTS's shear history, unclipped normal force) or
        ``yade`` (YADE's own Mindlin: a sum of shear increments, clipped, YADE's default
        sphere geometry).
    wall_cohesion, wall_cohesion_energy_density:
        The law's cohesion on sphere–``Facet``/``Wall``/``Box`` contacts too (k: the
        spheres' unless given); their Hertz–Mindlin and friction stay YADE's.
    skin:
        The Verlet skin of the pair list [m]; None: a quarter of the smallest radius.
    label:
        The label of the engine's PyRunner (``<label>`` after the InteractionLoop,
        ``<label>_masks`` before the collider), and the name the engine is registered
        under in ``__main__``.

    The scene must have its engines (a collider, an InteractionLoop, a NewtonIntegrator)
    and may already have bodies and interactions: the spheres' contacts are taken over
    with their shear history. Call it once per scene.
    """
    from yade import (
        Ig2_Box_Sphere_ScGeom,
        Ig2_Facet_Sphere_ScGeom,
        Ig2_Sphere_Sphere_ScGeom,
        Ig2_Wall_Sphere_ScGeom,
        Ip2_FrictMat_FrictMat_MindlinPhys,
        Law2_ScGeom_MindlinPhys_Mindlin,
        O,
        PyRunner,
    )

    import __main__
    from comparison.yade.engines import CALLBACK_PAIRS_BIT

    try:
        model = _model(law, cohesion_energy_density, friction, restitution, friction_cap,
                       kinematics)  # fmt: skip
        _check("wall_cohesion", wall_cohesion, isinstance(wall_cohesion, bool),
               "give True or False")  # fmt: skip
        wall_k = 0.0
        if wall_cohesion and law != "none":
            wall_k = (cohesion_energy_density if wall_cohesion_energy_density is None
                      else wall_cohesion_energy_density)  # fmt: skip
            _check("wall_cohesion_energy_density", wall_k,
                   isinstance(wall_k, int | float) and math.isfinite(wall_k) and wall_k >= 0.0,
                   "give a finite number >= 0 [J/m^3], or None for the spheres' value")  # fmt: skip
        _check("skin", skin, skin is None or (isinstance(skin, int | float) and skin > 0.0),
               "give a length > 0 [m], or None")  # fmt: skip
        if O.periodic:
            raise CohesionError("add_cohesion: periodic cells are not supported (the pair "
                                "search does not wrap); use walls")  # fmt: skip
        if any(b is not None and b.isClump for b in O.bodies):
            raise CohesionError("add_cohesion: the scene has clumps; clumps are not supported "
                                "(use spheres)")  # fmt: skip
        engines = list(O.engines)
        where = _find_engines(engines)
        if any(e.__class__.__name__ == "PyRunner" and getattr(e, "label", "") == label
               for e in engines):  # fmt: skip
            raise CohesionError(
                f"add_cohesion: O.engines has an engine labelled {label!r} already; call "
                "add_cohesion once, or give another label"
            )
    except (CohesionError, ValueError) as err:
        raise CohesionError(str(err)) from None

    _patch_body_container(O.bodies)
    bit = CALLBACK_PAIRS_BIT
    engine = CohesionEngine(model, kinematics, bit, float(wall_k), skin)
    engine._mask_new()
    # YADE's own Hertz–Mindlin for the walls, with the law's damping
    loop = engines[where.loop]
    have = {f.__class__.__name__ for f in loop.geomDispatcher.functors}
    geoms = list(loop.geomDispatcher.functors)
    for cls in (Ig2_Facet_Sphere_ScGeom, Ig2_Wall_Sphere_ScGeom, Ig2_Box_Sphere_ScGeom):
        if cls.__name__ not in have:
            geoms.append(cls(hertzian=True) if cls is Ig2_Facet_Sphere_ScGeom else cls())
    if "Ig2_Sphere_Sphere_ScGeom" not in have:
        geoms.append(Ig2_Sphere_Sphere_ScGeom())
    loop.geomDispatcher.functors = geoms
    loop.physDispatcher.functors = [Ip2_FrictMat_FrictMat_MindlinPhys(betan=model.beta,
                                                                      betas=model.beta)]
    loop.lawDispatcher.functors = [Law2_ScGeom_MindlinPhys_Mindlin()]
    # a fresh collider with the bit avoided (its first full sort creates again the
    # interactions the masks allow: erased ones would not come back otherwise)
    old = engines[where.collider]
    collider = type(old)(list(old.boundDispatcher.functors))
    for key, value in old.dict().items():
        if key not in ("numReinit", "numAction", "boundDispatcher", "newton"):
            setattr(collider, key, value)
    collider.avoidSelfInteractionMask = old.avoidSelfInteractionMask | bit
    engines[where.collider] = collider
    for e in engines:  # YADE's factories give new spheres the bit themselves
        if e.__class__.__name__.endswith("Factory") and hasattr(e, "mask"):
            e.mask = e.mask | bit
    setattr(__main__, label, engine)
    if any(b is not None for b in O.bodies):
        engine._rescan(adopt=True)
    engines.insert(where.loop + 1, PyRunner(command=f"{label}.step()", iterPeriod=1,
                                            label=label))  # fmt: skip
    engines.insert(where.collider, PyRunner(command=f"{label}.pre()", iterPeriod=1,
                                            label=f"{label}_masks"))  # fmt: skip
    O.engines = engines
    return engine
