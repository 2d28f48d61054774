"""Area-based cohesion in YADE 2023.02a: Hertz–Mindlin plus a Python force callback.

YADE has no law with a force proportional to the contact area and Debian ships
no headers to build one (docs/engines.md), so the cohesion laws of
:mod:`comparison.laws` are added to YADE's own Hertz–Mindlin by a
:class:`CohesionCallback` that a ``PyRunner`` calls once per step between the
``InteractionLoop`` and the ``NewtonIntegrator``. It sees the positions the
InteractionLoop used and adds its forces before they are integrated
(:func:`install` builds the list)::

    ForceResetter
    InsertionSortCollider([Bo1_Sphere_Aabb, Bo1_Facet_Aabb])
    [PyRunner(iterPeriod=1, initRun=True)]        # callback.before(): cap "tan" mode only
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(avoidGranularRatcheting=False),
                     Ig2_Facet_Sphere_ScGeom(hertzian=True)],
                    [Ip2_FrictMat_FrictMat_MindlinPhys(betan=b, betas=b)],
                    [Law2_ScGeom_MindlinPhys_Mindlin])
    PyRunner(iterPeriod=1, initRun=True)          # callback() (not for plain HM)
    ...extra engines (recorders, ...)
    NewtonIntegrator(damping=0, gravity=g)

with ``b = laws.yade_beta(e)`` (LIGGGHTS/EDEM damping; YADE's ``en``/``es``
use a different fit) and each material's ``frictionAngle = atan(mu)``.

Base law as LIGGGHTS 3.8.0 computes it (checked on this machine to 1e-9 by the
contact scenarios): Y*, G*, R*, m* and both damping coefficients agree; a facet
is a fixed massless body, so m* is the sphere's mass and, with
``hertzian=True``, R* = r (1 - 1e-8); a wall mixes through its own material.

Normal-force clipping: YADE clips the Hertz + damping force to >= 0, LIGGGHTS
3.8 does not (its viscous term makes it attractive at the end of an impact).
The cohesion force is added on top, unclipped. With ``unclip_normal`` the
callback also adds the negative part YADE dropped, min(F_HM, 0), computed with
:func:`comparison.laws.hertz_normal_force` from the overlap and the normal
velocity: LIGGGHTS's normal force exactly. (In leapfrog the velocity the
InteractionLoop used at step n is (x(n) − x(n−1))/dt, so it comes from the
positions read in bulk.) What remains different: while YADE clips it also
zeroes the shear force (its Coulomb cap is tan(phi)·0); LIGGGHTS caps it at
mu |F_HM| instead.

Friction caps (``laws.CAP_NAMES``):

``hertz``
    YADE's own Mohr–Coulomb cap, |Fs| <= tan(phi) |F_HM| with F_HM the
    (clipped) Hertz + damping normal force: this cap exactly. The callback
    only adds forces and works in bulk: it reads all positions with
    ``utils.coordsAndDisplacements``, evaluates a Verlet list of candidate
    sphere pairs (rebuilt when a sphere has moved half the skin) in numpy and
    calls ``O.forces.addF`` once per sphere: its cost grows with the number of
    spheres, not of contacts.
``hertz_minus_cohesion``
    cap = mu |F_HM − F_coh| (LIGGGHTS ``tangential_reduce on``), exact, in one
    of two ways. Mode "tan" (particle–particle contacts; walls without wall
    cohesion): a second PyRunner *before* the InteractionLoop computes, in
    bulk, each contact's F_HM of this step (its overlap and v(n − 1/2) are
    known then) and writes tan(phi) = mu |F_HM − F_coh| / |F_n| into the
    interaction (|F_n| = YADE's clipped normal force), so that YADE's own
    Mohr–Coulomb step applies this cap with LIGGGHTS's branches (sliding:
    elastic force rescaled to the cap, no damping; sticking: elastic +
    damping) and keeps ``shearElastic``, ``shearForce`` and ``isSliding``
    right. Interaction physics are cached per Verlet pair, so the cost is
    one attribute write per contact. A contact that starts in a step has no
    interaction before the loop; it is created with ``frictionAngle =
    atan(1e15)`` (the particle materials' angle in this mode), i.e. YADE does
    not slide it, and the callback caps it after the loop by correction, as
    mode "correct" does. Mode "correct" (with wall cohesion: every capped
    contact): after the loop, where |shearElastic| > cap the callback rescales
    ``shearElastic`` (the incremental history YADE rotates and increments
    next step) and ``shearForce``, sets ``isSliding``, and adds the difference
    to the force and torque YADE applied (at the contact point, as
    ``applyForceAtContactPoint``). Wall contacts without wall cohesion keep
    YADE's own cap, the same cap there (the wall material keeps
    ``atan(mu_wall)`` and YADE takes the smaller angle of the two materials).
    F_HM in the cap is the normal force applied: clipped, or not with
    ``unclip_normal``; while YADE clips (F_n = 0) its cap is 0 whatever
    tan(phi) (see the clipping note above).

Particle–wall cohesion is optional (``wall_cohesion``, off by default); it is
computed per real sphere–facet interaction from YADE's ``ScGeom`` (overlap
``penetrationDepth``, ``normal``), so a sphere touching two facets gets two
cohesion forces exactly as it gets two Hertz forces.

Shear history: YADE's Mindlin increments the shear *force* with the current
stiffness (Fs += −ks(δ) vs dt); LIGGGHTS stores the shear *displacement* and
multiplies it by the current stiffness (Fs = −kt(δ) Σ vs dt). They differ
while the overlap changes under a tangential load (at first touch YADE's
elastic force lags, so the contact starts sliding a few steps later). This
is not changed here. The relative velocity is LIGGGHTS's: the Ig2 runs with
``avoidGranularRatcheting=False`` (lever r − δ/2, no scaling; see
:func:`interaction_loop`).

Requirements: the spheres are bodies ``0 .. n-1`` (appended before anything
else) and are never erased while the callback runs; facets may be erased.

This module runs inside ``yade``: it imports only numpy, the standard library
and :mod:`comparison.laws` at module level; ``yade`` is imported inside the
functions that need it, and scipy (optional: Verlet rebuild, sparse sums) too.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from comparison import laws
from comparison import yade_walls as walls_mod

#: tan(phi) of a material whose contacts the callback caps: YADE never slides them.
UNCAPPED_TAN = 1.0e15
UNCAPPED_FRICTION_ANGLE = math.atan(UNCAPPED_TAN)
#: Default Verlet skin of the cohesion pair list, in units of the smallest radius.
DEFAULT_SKIN_RADII = 0.25
#: Up to this many facets the wall contacts are found facet by facet (``withBody``),
#: above it by one pass over all real interactions.
WITH_BODY_MAX_FACETS = 16
#: Overlaps within this fraction of r_i + r_j of 0 are read from YADE, not inferred
#: from the callback's own overlaps (which agree with YADE's to rounding).
EDGE_OVERLAP = 1.0e-9
#: ``refR1 / r`` of YADE's ``Ig2_Facet_Sphere_ScGeom(hertzian=True)`` (measured): a facet
#: contact has R* = r·1e8 r/(r + 1e8 r) = r (1 − 1e-8).
FACET_REF_RADIUS_FACTOR = 1.0e8


@dataclass(frozen=True)
class ContactModel:
    """Contact parameters of a YADE run with one cohesion law.

    Parameters
    ----------
    law:
        One of :data:`comparison.laws.LAW_NAMES`.
    cohesion_energy_density:
        k of F = k A for particle–particle contacts [J/m³].
    friction:
        mu = tan(phi) of particle–particle contacts.
    restitution:
        Coefficient of restitution e (one value for every pair; LIGGGHTS-style
        damping through ``laws.yade_beta``).
    friction_cap:
        ``hertz`` | ``hertz_minus_cohesion``; None means ``laws.DEFAULT_CAP[law]``.
    wall_cohesion:
        Also apply the law to particle–wall (facet) contacts. Off by default.
    wall_friction:
        mu of particle–wall contacts; None means ``friction``.
    wall_cohesion_energy_density:
        k of particle–wall contacts; None means ``cohesion_energy_density``.
    unclip_normal:
        Add back the attractive part of the Hertz + damping normal force that
        YADE clips, as LIGGGHTS 3.8 (see the module doc). Off by default.
    secant_shear:
        Give sphere–sphere contacts LIGGGHTS's shear history: before each step
        the callback rescales every contact's elastic shear force by
        k_s(δ_now)/k_s(δ_prev) = sqrt(δ_now/δ_prev), so that it is the stored
        displacement times the current stiffness (LIGGGHTS) rather than YADE's
        sum of increments at the stiffness of each step. One Python write per
        contact and step. Off by default.
    callback_cap:
        Cap the contacts in the callback (see the module doc). None (default):
        only for ``hertz_minus_cohesion`` with a cohesive law. True with
        ``hertz_minus_cohesion`` and no cohesion reproduces YADE's own cap: a
        check of the callback path.
    """

    law: str
    cohesion_energy_density: float
    friction: float
    restitution: float
    friction_cap: str | None = None
    wall_cohesion: bool = False
    wall_friction: float | None = None
    wall_cohesion_energy_density: float | None = None
    unclip_normal: bool = False
    callback_cap: bool | None = None
    secant_shear: bool = False

    def __post_init__(self) -> None:
        laws.check_law(self.law)
        laws.resolve_cap(self.law, self.friction_cap)
        laws.damping_beta(self.restitution)
        for name in (
            "cohesion_energy_density",
            "friction",
            "wall_friction",
            "wall_cohesion_energy_density",
        ):
            value = getattr(self, name)
            if value is not None and not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"{name} must be finite and >= 0 (got {value!r})")
        if self.callback_cap and self.cap != "hertz_minus_cohesion":
            raise ValueError(
                "callback_cap=True needs friction_cap 'hertz_minus_cohesion' "
                "(the 'hertz' cap is YADE's own)"
            )

    @property
    def cap(self) -> str:
        """The resolved friction cap."""
        return laws.resolve_cap(self.law, self.friction_cap)

    @property
    def k(self) -> float:
        """Particle–particle cohesion energy density (0 for law ``none``)."""
        return 0.0 if self.law == "none" else float(self.cohesion_energy_density)

    @property
    def k_wall(self) -> float:
        """Particle–wall cohesion energy density (0 unless ``wall_cohesion``)."""
        if not self.wall_cohesion or self.law == "none":
            return 0.0
        k = self.wall_cohesion_energy_density
        return float(self.cohesion_energy_density if k is None else k)

    @property
    def mu_wall(self) -> float:
        """Particle–wall friction coefficient."""
        return float(self.friction if self.wall_friction is None else self.wall_friction)

    @property
    def beta(self) -> float:
        """YADE's ``betan`` = ``betas``."""
        return laws.yade_beta(self.restitution)

    @property
    def caps_in_callback(self) -> bool:
        """Whether the callback applies the friction cap of particle–particle contacts."""
        if self.callback_cap is not None:
            return bool(self.callback_cap)
        return self.cap == "hertz_minus_cohesion" and self.k > 0.0

    @property
    def caps_walls_in_callback(self) -> bool:
        """Whether the callback also caps particle–wall contacts (only with wall cohesion)."""
        return self.caps_in_callback and self.wall_cohesion

    @property
    def needs_callback(self) -> bool:
        """False for plain Hertz–Mindlin (no cohesion, YADE's own cap, clipping kept)."""
        return (
            self.k > 0.0
            or self.k_wall > 0.0
            or self.caps_in_callback
            or self.unclip_normal
            or self.secant_shear
        )

    def wall_material(self, young: float, poisson: float) -> walls_mod.WallMaterial:
        """The particle–wall contact parameters of a LIGGGHTS mesh wall (:mod:`yade_walls`)."""
        return walls_mod.WallMaterial(
            young=young,
            poisson=poisson,
            friction=self.mu_wall,
            restitution=self.restitution,
            cohesion_energy_density=self.k_wall,
            law=self.law,
            cap=self.cap,
            clip=not self.unclip_normal,
        )

    def friction_angle(self, *, wall: bool) -> float:
        """``frictionAngle`` for a particle (``wall=False``) or wall material."""
        if wall:
            if self.caps_walls_in_callback:
                return UNCAPPED_FRICTION_ANGLE
            return math.atan(self.mu_wall)
        return UNCAPPED_FRICTION_ANGLE if self.caps_in_callback else math.atan(self.friction)

    def describe(self) -> dict[str, Any]:
        """JSON-able summary for meta files."""
        return {
            "law": self.law,
            "friction_cap": self.cap,
            "cohesion_energy_density": self.k,
            "wall_cohesion": self.wall_cohesion,
            "wall_cohesion_energy_density": self.k_wall,
            "friction": self.friction,
            "wall_friction": self.mu_wall,
            "restitution": self.restitution,
            "betan": self.beta,
            "betas": self.beta,
            "unclip_normal": self.unclip_normal,
            "secant_shear": self.secant_shear,
            "cap_in_callback": self.caps_in_callback,
            "wall_cap_in_callback": self.caps_walls_in_callback,
        }


# ------------------------------------------------------------------ YADE objects


def frict_mat(
    model: ContactModel,
    young: float,
    poisson: float,
    density: float,
    *,
    wall: bool,
    label: str = "",
) -> Any:
    """A ``FrictMat`` with the friction angle the model needs (see the module doc)."""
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
) -> tuple[list[Any], CohesionCallback | None]:
    """The engine list of a run, and its callback (None for plain Hertz–Mindlin).

    ``radii[i]`` is the radius of sphere body ``i`` (the spheres are bodies
    ``0 .. n-1`` and must exist already); ``facet_ids`` are the wall facets
    (needed for wall cohesion and ``unclip_normal``); ``rigid_groups`` lists
    facets that always move together (a punch, the die), so that the callback
    reads one velocity per group. ``extra_engines`` go
    after the callback, before the NewtonIntegrator (a recorder there sees the
    complete force). ``mesh_walls`` are walls whose contacts the callback computes
    as LIGGGHTS's meshes (:mod:`comparison.yade_walls`), each with the id of a
    facet body it moves with (None: fixed); their YADE facets must not interact.
    The callback is registered as ``__main__.<name>`` for its PyRunner. Assign the
    list to ``O.engines``; set ``O.dt`` yourself. To switch models mid-run call this
    again and :func:`set_friction_angles`.
    """
    from yade import (
        Bo1_Facet_Aabb,
        Bo1_Sphere_Aabb,
        ForceResetter,
        InsertionSortCollider,
        NewtonIntegrator,
        PyRunner,
    )

    import __main__

    engines: list[Any] = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=verlet_dist),
        interaction_loop(model),
    ]
    callback = None
    if model.needs_callback or mesh_walls:
        callback = CohesionCallback(
            model,
            radii,
            facet_ids=facet_ids,
            rigid_groups=rigid_groups,
            skin=skin,
            mesh_walls=mesh_walls,
        )
        setattr(__main__, name, callback)
        if callback.mode == "tan" or model.secant_shear:  # contacts set before the loop
            engines.insert(
                2,
                PyRunner(
                    command=f"{name}.before()", iterPeriod=1, initRun=True, label="cohesion_before"
                ),
            )
        engines.append(PyRunner(command=f"{name}()", iterPeriod=1, initRun=True, label="cohesion"))
    engines.extend(extra_engines)
    engines.append(NewtonIntegrator(damping=0.0, gravity=tuple(gravity), label="newton"))
    return engines, callback


# ------------------------------------------------------------------ the callback


class CohesionCallback:
    """Adds the cohesion forces (and the ``hertz_minus_cohesion`` cap) each step.

    Call it once per step from a PyRunner placed between the InteractionLoop
    and the NewtonIntegrator (see :func:`install`). :meth:`stats` reports its
    cost.
    """

    def __init__(
        self,
        model: ContactModel,
        radii: Sequence[float],
        *,
        facet_ids: Sequence[int] = (),
        rigid_groups: Sequence[Sequence[int]] = (),
        skin: float | None = None,
        mesh_walls: Sequence[tuple[walls_mod.MeshWall, int | None]] = (),
    ) -> None:
        from yade import O, utils

        self.model = model
        self.law = model.law
        self.k = model.k
        self.k_wall = model.k_wall
        self.unclip = model.unclip_normal
        self.capped = model.caps_in_callback
        self.walls_capped = model.caps_walls_in_callback
        #: "bulk": cohesion forces only (YADE's own cap); "tan": the cap of each contact
        #: set as its tan(phi) before the InteractionLoop (:meth:`before`);
        #: "correct": contacts capped after the InteractionLoop (needed for walls)
        self.mode = "bulk" if not self.capped else ("correct" if self.walls_capped else "tan")
        self.secant = model.secant_shear
        if self.secant and self.mode == "correct":
            raise ValueError("secant_shear does not combine with capping walls in the callback")
        self._pending: tuple[Any, ...] | None = None
        #: per Verlet pair: the contact's MindlinPhys (or None) and the overlap of the
        #: last call (see :meth:`_contact_phys`)
        self._phys = np.zeros(0, dtype=object)
        self._phys_ok = np.zeros(0, dtype=bool)  #: whether ``_phys`` holds the live one
        self._delta_prev: np.ndarray | None = None
        self._delta_last = np.zeros(0)
        self._phys_iter = -2
        self._v_last: np.ndarray | None = None
        self.radius = np.asarray(radii, dtype=float)
        self.n = n = int(self.radius.size)
        if n == 0:
            raise ValueError("no spheres")
        young, poisson, mass = [], [], []
        for i in range(n):
            b = O.bodies[i]
            if b is None or b.shape.__class__.__name__ != "Sphere":
                raise ValueError(f"body {i} is not a sphere: the spheres must be bodies 0..{n - 1}")
            if not math.isclose(b.shape.radius, self.radius[i], rel_tol=1e-12):
                raise ValueError(
                    f"radii[{i}] = {self.radius[i]!r} but body {i} has radius {b.shape.radius!r}"
                )
            young.append(b.material.young)
            poisson.append(b.material.poisson)
            mass.append(b.state.mass)
        self.young = np.asarray(young)
        self.poisson = np.asarray(poisson)
        self.mass = np.asarray(mass)
        self.facet_ids = [int(f) for f in facet_ids]
        if any(f < n for f in self.facet_ids):
            raise ValueError("facet ids must come after the sphere ids")
        self.facet_set = frozenset(self.facet_ids)
        self.size = max([n, *(f + 1 for f in self.facet_ids)])
        # velocity key of each facet: its group (rigid_groups) or itself
        self._vel_key = np.arange(self.size)
        self._groups = [list(map(int, g)) for g in rigid_groups if len(g)]
        for k, group in enumerate(self._groups):
            if not set(group) <= self.facet_set:
                raise ValueError("rigid_groups must contain facet ids only")
            self._vel_key[group] = self.size + k
        # elastic constants by body id (spheres and facets), for the wall Hertz force
        self._young_by_id = np.zeros(self.size)
        self._poisson_by_id = np.zeros(self.size)
        #: the spheres' State objects (reading ``states[i].angVel`` costs a third of
        #: ``O.bodies[i].state.angVel``)
        self._states = [O.bodies[i].state for i in range(n)]
        self._young_by_id[:n], self._poisson_by_id[:n] = self.young, self.poisson
        for f in self.facet_ids:
            mat = O.bodies[f].material
            self._young_by_id[f], self._poisson_by_id[f] = mat.young, mat.poisson
        self.skin = float(DEFAULT_SKIN_RADII * self.radius.min() if skin is None else skin)
        if not self.skin > 0.0:
            raise ValueError(f"skin must be > 0 (got {self.skin!r})")
        self._O = O
        self._coords = utils.coordsAndDisplacements
        self._ref: np.ndarray | None = None
        self._half_skin_component = 0.5 * self.skin / math.sqrt(3.0)
        self._live = -1
        self._live_seen = -2
        self._facets_live: list[int] = []
        #: True when nothing moves the spheres (no NewtonIntegrator: the frozen-state
        #: tool); the velocities are then read from the bodies every step
        self.positions_frozen = False
        self._x_prev: np.ndarray | None = None
        self._iter_prev = -2
        self._dt_prev = 0.0
        self._x_before: np.ndarray | None = None
        self._iter_before = -2
        #: LIGGGHTS mesh walls: (wall, anchor facet id or None, anchor position at start)
        self.mesh_walls: dict[str, tuple[walls_mod.MeshWall, int | None, np.ndarray]] = {}
        for wall, anchor in mesh_walls:
            p0 = np.zeros(3)
            if anchor is not None:
                p = O.bodies[anchor].state.pos
                p0 = np.array([p[0], p[1], p[2]]) - wall.offset
            self.mesh_walls[wall.name] = (wall, anchor, p0)
        #: the walls evaluated together, one numpy pass per step
        self._wall_group = walls_mod.MeshGroup([w for w, _, _ in self.mesh_walls.values()])
        # counters
        self.calls = 0
        self.calls_before = 0
        self.seconds = 0.0
        #: seconds of ``seconds`` spent reading YADE in bulk (positions, spins),
        #: reading/writing single interactions (``contacts``) and adding forces
        #: (``apply``); the rest is numpy (``compute`` in :meth:`stats`)
        self.split = {"read": 0.0, "contacts": 0.0, "apply": 0.0}
        self.rebuilds = 0
        self.corrections = 0
        self.cohesive_contacts = 0

    # ---------------------------------------------------------- public

    def __call__(self) -> None:
        t0 = time.perf_counter()
        if self.mode == "tan":
            self._after_tan()
            self.calls += 1
            self.seconds += time.perf_counter() - t0
            return
        # the InteractionLoop moved nothing since before() read them in this step
        x = self._x_before if self._iter_before == self._O.iter else self.positions()
        v = self._velocities(x) if (self.unclip or self.capped or self.mesh_walls) else None
        fx = np.zeros((self.size, 3))  # one row per body
        tq = np.zeros((self.n, 3)) if self.mesh_walls else None
        walls = False
        if self.capped:
            tq = np.zeros((self.n, 3))
            self._capped_step(x, v, fx, tq)
            walls = self.walls_capped
            if self.unclip and not self.walls_capped:
                walls = self._walls(x, v, fx)
        else:
            if self.k > 0.0 or self.unclip:
                self._pairs(x, v, fx)
            if (self.k_wall > 0.0 or self.unclip) and self.facet_ids:
                walls = self._walls(x, v, fx)
        if self.mesh_walls:
            assert v is not None and tq is not None
            self._mesh_wall_forces(x, v, fx, tq)
        self._apply(fx, tq, walls)
        self.calls += 1
        self.seconds += time.perf_counter() - t0

    def before(self) -> None:
        """Mode "tan", before the InteractionLoop: forces, and each contact's tan(phi).

        YADE caps a contact at tan(phi)·|F_n| with F_n its (clipped) Hertz +
        damping force. That force at this step is known before the loop: the
        overlap and v(n − 1/2) come from the positions. So tan(phi) =
        mu |F_HM − F_coh| / F_n makes YADE's own cap the LIGGGHTS
        ``tangential_reduce`` cap, with its own exact sliding (rescale, no
        damping) and sticking (elastic + damping) branches. A contact that
        starts in this step has no interaction yet: it is capped afterwards
        (:meth:`__call__`), by correction.
        """
        t0 = time.perf_counter()
        x = self._x_before = self.positions()
        self._iter_before = self._O.iter
        if self.mode != "tan":  # secant shear only; the forces come after the loop
            delta = self._pair_overlaps(x)
            self._secant(delta, self._contact_phys(delta))
            self.calls_before += 1
            self.seconds += time.perf_counter() - t0
            return
        v = self._velocities(x)
        fx = np.zeros((self.size, 3))
        out = self._pairs(x, v, fx, hertz=True)
        self._apply(fx, None, False)  # the ForceResetter has run: add the forces now
        self._pending = None
        if out is not None:
            delta, dv, dist, fhm, fcoh = out
            live = self._contact_phys(delta)
            rows = np.flatnonzero(delta > 0.0)
            fpos = np.maximum(fhm[rows], 0.0)  # YADE's |normal force|
            applied = fhm[rows] if self.unclip else fpos
            cap = np.asarray(
                laws.coulomb_cap(self.model.friction, applied, fcoh[rows], "hertz_minus_cohesion")
            )
            tan = np.divide(cap, fpos, out=np.zeros_like(cap), where=fpos > 0.0)
            known = np.zeros(delta.size, dtype=bool)
            known[live] = True
            tan_live = tan[known[rows]].tolist()
            t1 = time.perf_counter()
            if self.secant:  # one pass: LIGGGHTS's shear history (see _secant) and the cap
                factor = np.sqrt(delta[live] / self._delta_last[live]).tolist()
                for phys, t, f in zip(self._phys[live].tolist(), tan_live, factor, strict=True):
                    phys.shearElastic = phys.shearElastic * f
                    phys.tangensOfFrictionAngle = t
            else:
                for phys, t in zip(self._phys[live].tolist(), tan_live, strict=True):
                    phys.tangensOfFrictionAngle = t
            self.split["contacts"] += time.perf_counter() - t1
            new = np.flatnonzero(~known[rows])
            if new.size:
                sel = rows[new]
                self._pending = (x, sel, cap[new], delta[sel], dv[:, sel] / dist[sel])
        self.calls_before += 1
        self.seconds += time.perf_counter() - t0

    def _pair_overlaps(self, x: np.ndarray) -> np.ndarray:
        """Overlap r_i + r_j − |x_i − x_j| of every Verlet pair (rebuilt as needed)."""
        ref = self._ref
        if ref is None or float(np.abs(x - ref).max()) > self._half_skin_component:
            self._rebuild(x)
        npairs = self._pi.size
        dv = (x.ravel()[self._flat_i] - x.ravel()[self._flat_j]).reshape(3, npairs)
        return self._rsum - np.sqrt(np.einsum("ij,ij->j", dv, dv))

    def _contact_phys(self, delta: np.ndarray) -> np.ndarray:
        """Verlet rows whose YADE interaction exists now (before the loop), phys cached.

        A pair whose overlap at the previous step (``self._delta_prev``, the
        same positions YADE's loop used then) was positive has a real
        interaction now, created at the latest in that step's loop; its
        ``MindlinPhys`` is cached in ``self._phys`` until the pair separates
        (YADE then erases the interaction and a new contact gets a new phys).
        Overlaps within :data:`EDGE_OVERLAP` of 0, and every contact on the
        first call or after a gap in the steps, are looked up in YADE instead.
        Rows touching now but not returned are contacts that start in this step.
        """
        omega = self._O
        it = omega.iter
        cache, ok = self._phys, self._phys_ok
        prev = self._delta_prev
        touching = delta > 0.0
        if prev is None or it != self._phys_iter + 1:
            prev = np.zeros(delta.size)
            check = np.flatnonzero(touching)  # unknown history: ask YADE
        else:
            edge = np.abs(prev) <= EDGE_OVERLAP * self._rsum
            check = np.flatnonzero(touching & (edge | ((prev > 0.0) & ~ok)))
        live = touching & (prev > 0.0)
        ok &= live  # a pair that is not in contact (or only starts now) has no valid phys
        if check.size:
            t0 = time.perf_counter()
            interactions = omega.interactions
            for r, i, j in zip(check.tolist(), self._pi[check].tolist(),
                               self._pj[check].tolist(), strict=True):  # fmt: skip
                inter = interactions[i, j] if interactions.has(i, j) else None
                if inter is None or not inter.isReal:
                    ok[r] = live[r] = False
                    continue
                cache[r] = inter.phys
                prev[r] = inter.geom.penetrationDepth
                ok[r] = live[r] = prev[r] > 0.0
            self.split["contacts"] += time.perf_counter() - t0
        self._delta_prev = delta
        self._delta_last = prev
        self._phys_iter = it
        return np.flatnonzero(live)

    def _secant(self, delta: np.ndarray, live: np.ndarray) -> None:
        """Rescale each sphere–sphere contact's elastic shear force to the current overlap.

        Before the InteractionLoop each live contact (:meth:`_contact_phys`) holds
        the elastic shear force of the previous step, at the stiffness of the
        overlap then, ``self._delta_last``; k_s ∝ sqrt(δ), so shearElastic *=
        sqrt(δ/δ_prev) makes YADE's history LIGGGHTS's (stored displacement ×
        current stiffness). One read and one write per contact.
        """
        if live.size == 0:
            return
        factor = np.sqrt(delta[live] / self._delta_last[live])
        t0 = time.perf_counter()
        for phys, f in zip(self._phys[live].tolist(), factor.tolist(), strict=True):
            phys.shearElastic = phys.shearElastic * f
        self.split["contacts"] += time.perf_counter() - t0

    def _remap_contacts(self, pi: np.ndarray, pj: np.ndarray) -> None:
        """Carry the cached phys and previous overlaps over to a rebuilt Verlet list.

        A pair new to the list was farther than r_i + r_j at the last step (the
        skin guarantees it), so it starts with no contact.
        """
        n = self.n
        key = pi * n + pj  # sorted: the list is ordered by (pi, pj)
        phys = np.full(key.size, None, dtype=object)
        ok = np.zeros(key.size, dtype=bool)
        prev = np.full(key.size, -1.0)
        old_key = getattr(self, "_pair_key", None)
        if old_key is not None and old_key.size and self._delta_prev is not None:
            idx = np.minimum(np.searchsorted(old_key, key), old_key.size - 1)
            same = old_key[idx] == key
            phys[same] = self._phys[idx[same]]
            ok[same] = self._phys_ok[idx[same]]
            prev[same] = self._delta_prev[idx[same]]
        self._pair_key = key
        self._phys, self._phys_ok = phys, ok
        if self._delta_prev is not None:
            self._delta_prev = prev

    def _after_tan(self) -> None:
        """Mode "tan", after the InteractionLoop: cap the contacts that started now."""
        pending, self._pending = self._pending, None
        fx = np.zeros((self.size, 3))
        tq = np.zeros((self.n, 3))
        if pending is not None:
            x, sel, cap, delta, n_ji = pending
            omega = self._O
            inters: list[Any] = []
            rows: list[int] = []
            ids: list[int] = []
            shear: list[float] = []
            t0 = time.perf_counter()
            for k, (i, j) in enumerate(
                zip(self._pi[sel].tolist(), self._pj[sel].tolist(), strict=True)
            ):
                if not omega.interactions.has(i, j):
                    continue
                inter = omega.interactions[i, j]
                if not inter.isReal:
                    continue
                self._phys[int(sel[k])] = inter.phys
                self._phys_ok[int(sel[k])] = True
                e = inter.phys.shearElastic
                inters.append(inter)
                rows.append(k)
                ids.extend((inter.id1, inter.id2))
                shear.extend((e[0], e[1], e[2]))
            self.split["contacts"] += time.perf_counter() - t0
            if inters:
                m = len(inters)
                r = np.asarray(rows, dtype=np.int64)
                ab = np.asarray(ids, dtype=np.int64).reshape(m, 2)
                id1, id2 = ab[:, 0], ab[:, 1]
                se = np.asarray(shear).reshape(m, 3).T
                se_norm = np.sqrt(np.einsum("ij,ij->j", se, se))
                # n_ji points from j to i (pair order); ScGeom's normal from id1 to id2
                flip = np.where(id1 == self._pi[sel][r], -1.0, 1.0)
                n12 = n_ji[:, r] * flip
                d = delta[r]
                arm1 = self.radius[id1] - 0.5 * d
                arm2 = self.radius[id2] - 0.5 * d
                slide = np.flatnonzero(se_norm > cap[r])
                if slide.size:
                    self._slide(
                        slide,
                        inters,
                        se,
                        se_norm,
                        cap[r],
                        id1,
                        id2,
                        np.ones(m, dtype=bool),
                        n12,
                        arm1,
                        arm2,
                        x,
                        fx,
                        tq,
                    )
        walls = False
        if self.unclip and self.facet_ids:  # YADE's facet contacts: their geometry exists now
            walls = self._walls(None, self._v_last, fx)
        if self.mesh_walls:  # the positions have not moved since before()
            assert self._x_before is not None and self._v_last is not None
            self._mesh_wall_forces(self._x_before, self._v_last, fx, tq)
        self._apply(fx, tq, walls)

    def remove_wall(self, name: str) -> None:
        """Stop computing the contacts of mesh wall ``name`` (e.g. the matrix removed)."""
        if self.mesh_walls.pop(name, None) is not None:
            self._wall_group.remove(name)

    def wall(self, name: str) -> walls_mod.MeshWall:
        """The mesh wall ``name`` (its :attr:`~comparison.yade_walls.MeshWall.force` etc.)."""
        return self.mesh_walls[name][0]

    def _mesh_wall_forces(
        self, x: np.ndarray, v: np.ndarray, fx: np.ndarray, tq: np.ndarray
    ) -> None:
        """The LIGGGHTS mesh contacts of every mesh wall, added to ``fx`` and ``tq``."""
        omega = self._O
        xs = np.ascontiguousarray(x.T)
        vs = np.ascontiguousarray(v.T)
        dt = omega.dt
        for wall, anchor, p0 in self.mesh_walls.values():
            if anchor is not None:
                s = omega.bodies[anchor].state
                p, u = s.pos, s.vel
                wall.offset = np.array([p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]])
                wall.velocity = np.array([u[0], u[1], u[2]])
        group = self._wall_group
        c = group.contacts(xs, self.radius)
        if c.sphere.size == 0:
            group.forces(c, vs, np.zeros((0, 3)), self.radius, self.mass, self.young,
                         self.poisson, dt)  # fmt: skip
            return
        touching, where = np.unique(c.sphere, return_inverse=True)
        t0 = time.perf_counter()  # one spin read per sphere touching any wall
        states = self._states
        flat = []
        for i in touching.tolist():
            w = states[i].angVel
            flat += (w[0], w[1], w[2])
        spin = np.asarray(flat).reshape(-1, 3)[where]
        self.split["read"] += time.perf_counter() - t0
        f, t = group.forces(c, vs, spin, self.radius, self.mass, self.young, self.poisson, dt)
        _accumulate(fx, c.sphere, f.T)
        _accumulate(tq, c.sphere, t.T)

    def positions(self) -> np.ndarray:
        """Sphere centres as a (3, n) array, read in bulk (the spheres are bodies 0..n-1)."""
        t0 = time.perf_counter()
        n = self.n
        cad = self._coords
        out = np.empty((3, n))
        xs = cad(0)[0]
        self._live = len(xs)  # bodies that exist: it drops when a facet is erased
        out[0] = np.fromiter(xs, float, n)
        out[1] = np.fromiter(cad(1)[0], float, n)
        out[2] = np.fromiter(cad(2)[0], float, n)
        self.split["read"] += time.perf_counter() - t0
        return out

    def stats(self) -> dict[str, Any]:
        """Calls, wall time spent, Verlet rebuilds, cap corrections.

        (No CPU clock: ``time.thread_time`` costs ~10 µs a call on this kind of
        virtual machine, a fifth of a small job's step.)
        """
        return {
            "calls": self.calls,
            "seconds": self.seconds,
            "us_per_call": 1e6 * self.seconds / self.calls if self.calls else None,
            "calls_before": self.calls_before,
            "split_seconds": {
                **self.split,
                "compute": self.seconds - sum(self.split.values()),
            },
            "verlet_rebuilds": self.rebuilds,
            "skin": self.skin,
            "cap_corrections": self.corrections,
            "cohesive_contacts_last": self.cohesive_contacts,
            "mesh_walls": {
                name: {"contacts_last": w.n_contacts, "rebuilds": w.rebuilds}
                for name, (w, _, _) in self.mesh_walls.items()
            },
        }

    # ---------------------------------------------------------- helpers

    def _velocities(self, x: np.ndarray) -> np.ndarray:
        """v(n − 1/2), the velocity the InteractionLoop used: (x(n) − x(n−1))/dt."""
        omega = self._O
        it, dt = omega.iter, omega.dt
        prev = self._x_prev
        if (
            prev is not None
            and not self.positions_frozen
            and it == self._iter_prev + 1
            and dt == self._dt_prev
        ):
            v = (x - prev) / dt
        else:  # first call (or a gap): read them
            v = np.empty((3, self.n))
            for i in range(self.n):
                s = omega.bodies[i].state.vel
                v[0, i], v[1, i], v[2, i] = s[0], s[1], s[2]
        self._x_prev = x
        self._iter_prev = it
        self._dt_prev = dt
        self._v_last = v
        return v

    def _hertz(
        self, delta: np.ndarray, approach: np.ndarray, ystar: Any, rstar: Any, mstar: Any
    ) -> np.ndarray:
        """LIGGGHTS's (unclipped) Hertz + damping normal force, positive repulsive."""
        return np.asarray(
            laws.hertz_normal_force(delta, approach, ystar, rstar, mstar, self.model.restitution)
        )

    # ---------------------------------------------------------- particle pairs in bulk

    def _pairs(
        self, x: np.ndarray, v: np.ndarray | None, fx: np.ndarray, *, hertz: bool = False
    ) -> tuple[np.ndarray, ...] | None:
        """Sphere–sphere cohesion (and unclipping) from the positions alone (Verlet list).

        Adds the forces to ``fx``. With ``hertz`` it returns the per-pair
        (delta, dv, dist, F_HM unclipped, F_coh) for the friction cap.
        """
        ref = self._ref
        if ref is None:
            self._rebuild(x)
        elif float(np.abs(x - ref).max()) > self._half_skin_component:
            # |displacement| <= sqrt(3) max |component|: rebuild before any sphere has
            # moved half the skin, so no pair closer than r_i + r_j can be missing
            self._rebuild(x)
        npairs = self._pi.size
        if npairs == 0:
            self.cohesive_contacts = 0
            return None
        fi, fj = self._flat_i, self._flat_j
        dv = (x.ravel()[fi] - x.ravel()[fj]).reshape(3, npairs)  # from j to i
        dist = np.sqrt(np.einsum("ij,ij->j", dv, dv))
        delta = self._rsum - dist
        if self.k > 0.0:  # normal force on i, positive repulsive
            if self._slope is not None:  # k A = k (dA/dδ) δ for the overlap-linear laws
                fn = np.maximum(delta, 0.0) * -self._slope
            else:
                fn = -np.asarray(laws.cohesion_force(self.law, self.k, delta, self._r1, self._r2))
        else:
            fn = np.zeros(npairs)
        fcoh = -fn if hertz else None
        fhm = None
        if self.unclip or hertz:
            assert v is not None
            w = (v.ravel()[fi] - v.ravel()[fj]).reshape(3, npairs)
            approach = -np.einsum("ij,ij->j", w, dv) / dist
            fhm = self._hertz(delta, approach, self._ystar, self._rstar, self._mstar)
            if self.unclip:
                fn = fn + np.minimum(fhm, 0.0)
        self.cohesive_contacts = int(np.count_nonzero(delta > 0.0))
        fv = dv * (fn / dist)
        if self._incidence is not None:
            fx[: self.n] += self._incidence @ fv.T
        else:
            w2 = np.concatenate((fv, -fv), axis=1)
            for c in range(3):
                fx[: self.n, c] += np.bincount(self._ids2, weights=w2[c], minlength=self.n)
        if hertz:
            return delta, dv, dist, fhm, fcoh
        return None

    def _area_slope(self) -> np.ndarray | None:
        """k dA/dδ per pair if the law's area is linear in the overlap, else None.

        Evaluates :func:`comparison.laws.cohesion_area` itself (at δ = 1 and
        checks it at two small overlaps), so the formula stays in one place.
        """
        if self.k <= 0.0 or self._pi.size == 0:
            return None
        r1, r2 = self._r1, self._r2
        slope = np.asarray(laws.cohesion_area(self.law, 1.0, r1, r2), dtype=float)
        for frac in (1e-6, 1e-2):
            delta = frac * (r1 + r2)
            area = np.asarray(laws.cohesion_area(self.law, delta, r1, r2), dtype=float)
            if not np.allclose(area, slope * delta, rtol=1e-12, atol=0.0):
                return None
        return self.k * slope

    def _rebuild(self, x: np.ndarray) -> None:
        """Candidate pairs closer than r_i + r_j + skin, their constants; reference positions."""
        r = self.radius
        cutoff = 2.0 * float(r.max()) + self.skin
        pts = np.ascontiguousarray(x.T)
        try:
            from scipy.spatial import cKDTree
        except ImportError:  # numpy only: blocks of an all-pairs distance matrix
            pairs = _pairs_bruteforce(pts, cutoff)
        else:
            pairs = cKDTree(pts).query_pairs(cutoff, output_type="ndarray")
        pi = np.asarray(pairs[:, 0], dtype=np.int64).reshape(-1)
        pj = np.asarray(pairs[:, 1], dtype=np.int64).reshape(-1)
        if pi.size:
            d = pts[pi] - pts[pj]
            keep = np.einsum("ij,ij->i", d, d) < (r[pi] + r[pj] + self.skin) ** 2
            pi, pj = pi[keep], pj[keep]
            order = np.lexsort((pj, pi))
            pi, pj = pi[order], pj[order]
        self._pi, self._pj = pi, pj
        n = self.n
        self._flat_i = np.concatenate((pi, pi + n, pi + 2 * n))
        self._flat_j = np.concatenate((pj, pj + n, pj + 2 * n))
        self._r1, self._r2 = r[pi], r[pj]
        self._rsum = self._r1 + self._r2
        self._slope = self._area_slope()
        if self.unclip or self.mode == "tan":
            self._ystar = laws.effective_young(
                self.young[pi], self.poisson[pi], self.young[pj], self.poisson[pj]
            )
            self._rstar = laws.equivalent_radius(self._r1, self._r2)
            self._mstar = laws.equivalent_mass(self.mass[pi], self.mass[pj])
        self._ids2 = np.concatenate((pi, pj))
        self._incidence = None
        try:
            from scipy import sparse
        except ImportError:
            pass
        else:
            p = np.arange(pi.size)
            self._incidence = sparse.csr_matrix(
                (
                    np.concatenate((np.ones(pi.size), -np.ones(pi.size))),
                    (self._ids2, np.concatenate((p, p))),
                ),
                shape=(self.n, pi.size),
            )
        if self.mode == "tan" or self.secant:  # keep the cached contacts of the pairs that stay
            self._remap_contacts(pi, pj)
        self._ref = x.copy()
        self.rebuilds += 1

    # ---------------------------------------------------------- walls (facets)

    def _wall_contacts(self) -> tuple[list[int], list[float]]:
        """(id1, id2) and (overlap, normal) of every real sphere–facet interaction."""
        omega = self._O
        if self._live != self._live_seen:  # a body was erased (or added): check the facets
            self._facets_live = [f for f in self.facet_ids if omega.bodies[f] is not None]
            self._live_seen = self._live
        ids: list[int] = []
        geo: list[float] = []
        add_ids, add_geo = ids.extend, geo.extend
        if len(self._facets_live) <= WITH_BODY_MAX_FACETS:
            # per facet: withBody walks the facet's potential interactions too (tall
            # facets have many), and crashes YADE on an erased id
            inters = [i for f in self._facets_live for i in omega.interactions.withBody(f)]
        else:  # many facets: one pass over the real interactions is cheaper
            n, facets = self.n, self.facet_set
            inters = [
                i
                for i in omega.interactions
                if (i.id1 >= n or i.id2 >= n) and (i.id1 in facets or i.id2 in facets)
            ]
        for inter in inters:
            g = inter.geom
            nv = g.normal
            add_ids((inter.id1, inter.id2))
            add_geo((g.penetrationDepth, nv[0], nv[1], nv[2]))
        return ids, geo

    def _facet_velocities(self, fids: np.ndarray) -> np.ndarray:
        """Velocities (3, m) of the facets ``fids`` (one read per facet or rigid group)."""
        omega = self._O
        keys = self._vel_key[fids]
        uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        vel = np.empty((3, uniq.size))
        for k, f in enumerate(fids[first].tolist()):  # a facet in contact: it exists
            s = omega.bodies[f].state.vel
            vel[0, k], vel[1, k], vel[2, k] = s[0], s[1], s[2]
        return vel[:, inverse]

    def _wall_cohesion(self, delta: np.ndarray, id1: np.ndarray, id2: np.ndarray) -> np.ndarray:
        """Cohesion force of sphere–facet rows (0 without wall cohesion)."""
        if self.k_wall <= 0.0:
            return np.zeros(delta.size)
        sph = np.where(id1 < self.n, id1, id2)
        return np.asarray(laws.cohesion_force(self.law, self.k_wall, delta, self.radius[sph]))

    def _wall_hertz(
        self,
        delta: np.ndarray,
        n12: np.ndarray,
        id1: np.ndarray,
        id2: np.ndarray,
        v: np.ndarray,
    ) -> np.ndarray:
        """Unclipped Hertz + damping force of sphere–facet rows, with YADE's facet R*."""
        sphere_is_1 = id1 < self.n
        sph = np.where(sphere_is_1, id1, id2)
        fac = np.where(sphere_is_1, id2, id1)
        vf = self._facet_velocities(fac)
        w = np.where(sphere_is_1, v[:, sph] - vf, vf - v[:, sph])  # v(id1) - v(id2)
        approach = np.einsum("ij,ij->j", w, n12)
        ystar = laws.effective_young(
            self.young[sph], self.poisson[sph], self._young_by_id[fac], self._poisson_by_id[fac]
        )
        r = self.radius[sph]
        rstar = laws.equivalent_radius(r, FACET_REF_RADIUS_FACTOR * r)
        return self._hertz(delta, approach, ystar, rstar, self.mass[sph])

    def _walls(self, x: np.ndarray, v: np.ndarray | None, fx: np.ndarray) -> bool:
        """Sphere–facet cohesion and unclipping from YADE's real facet interactions.

        Returns whether any facet got a force.
        """
        ids, geo = self._wall_contacts()
        if not ids:
            return False
        ab = np.asarray(ids, dtype=np.int64).reshape(-1, 2)
        id1, id2 = ab[:, 0], ab[:, 1]
        gm = np.asarray(geo).reshape(-1, 4).T
        fn = -self._wall_cohesion(gm[0], id1, id2)  # positive repulsive
        if self.unclip:
            assert v is not None
            fn += np.minimum(self._wall_hertz(gm[0], gm[1:], id1, id2, v), 0.0)
        # ScGeom's normal points from id1 to id2; a repulsive fn pushes id1 along -normal
        fv = gm[1:] * fn
        _accumulate(fx, id1, -fv)
        _accumulate(fx, id2, fv)
        return True

    # ---------------------------------------------------------- hertz_minus_cohesion

    def _capped_step(
        self, x: np.ndarray, v: np.ndarray | None, fx: np.ndarray, tq: np.ndarray
    ) -> None:
        """Cohesion and the cap mu |F_HM - F_coh| on every interaction the callback caps."""
        n = self.n
        walls = self.walls_capped
        facets = self.facet_set
        inters: list[Any] = []
        ids: list[int] = []
        shear: list[float] = []
        wall_rows: list[int] = []
        wall_geo: list[float] = []
        keep, add_ids, add_shear = inters.append, ids.extend, shear.extend
        for inter in self._O.interactions:
            a = inter.id1
            b = inter.id2
            if a >= n or b >= n:
                if not (walls and (a in facets or b in facets)):
                    continue
                g = inter.geom
                nv = g.normal
                wall_rows.append(len(inters))
                wall_geo.extend((g.penetrationDepth, nv[0], nv[1], nv[2]))
            s = inter.phys.shearElastic
            keep(inter)
            add_ids((a, b))
            add_shear((s[0], s[1], s[2]))
        m = len(inters)
        if m == 0:
            self.cohesive_contacts = 0
            return
        assert v is not None
        ab = np.asarray(ids, dtype=np.int64).reshape(m, 2)
        id1, id2 = ab[:, 0], ab[:, 1]
        se = np.asarray(shear).reshape(m, 3).T
        fcoh = np.zeros(m)
        fhm = np.zeros(m)  # Hertz + damping as LIGGGHTS (unclipped)
        mu = np.full(m, self.model.friction)
        n12 = np.zeros((3, m))  # ScGeom normal, from id1 to id2
        arm1 = np.zeros(m)
        arm2 = np.zeros(m)
        ss = np.ones(m, dtype=bool)
        w = np.asarray(wall_rows, dtype=np.int64)
        ss[w] = False
        s = np.flatnonzero(ss)
        if s.size:
            i, j = id1[s], id2[s]
            dv = x[:, j] - x[:, i]
            dist = np.sqrt(np.einsum("ij,ij->j", dv, dv))
            r1, r2 = self.radius[i], self.radius[j]
            delta = r1 + r2 - dist
            nn = dv / dist
            n12[:, s] = nn
            arm1[s] = r1 - 0.5 * delta
            arm2[s] = r2 - 0.5 * delta
            if self.k > 0.0:
                fcoh[s] = laws.cohesion_force(self.law, self.k, delta, r1, r2)
            approach = np.einsum("ij,ij->j", v[:, i] - v[:, j], nn)
            ystar = laws.effective_young(
                self.young[i], self.poisson[i], self.young[j], self.poisson[j]
            )
            fhm[s] = self._hertz(
                delta,
                approach,
                ystar,
                laws.equivalent_radius(r1, r2),
                laws.equivalent_mass(self.mass[i], self.mass[j]),
            )
        if w.size:
            gm = np.asarray(wall_geo).reshape(-1, 4).T
            n12[:, w] = gm[1:]
            fcoh[w] = self._wall_cohesion(gm[0], id1[w], id2[w])
            fhm[w] = self._wall_hertz(gm[0], gm[1:], id1[w], id2[w], v)
            mu[w] = self.model.mu_wall
        self.cohesive_contacts = int(np.count_nonzero(fcoh))
        applied = fhm if self.unclip else np.maximum(fhm, 0.0)
        # normal forces added here, positive repulsive: -F_coh and the clipped part
        fn = -fcoh + (np.minimum(fhm, 0.0) if self.unclip else 0.0)
        fv = n12 * fn
        _accumulate(fx, id1, -fv)
        _accumulate(fx, id2, fv)
        # Coulomb cap with the cohesion inside the normal force (LIGGGHTS tangential_reduce)
        cap = np.asarray(laws.coulomb_cap(mu, applied, fcoh, "hertz_minus_cohesion"))
        se_norm = np.sqrt(np.einsum("ij,ij->j", se, se))
        rows = np.flatnonzero(se_norm > cap)
        if rows.size:
            self._slide(rows, inters, se, se_norm, cap, id1, id2, ss, n12, arm1, arm2, x, fx, tq)

    def _slide(
        self,
        rows: np.ndarray,
        inters: list[Any],
        se: np.ndarray,
        se_norm: np.ndarray,
        cap: np.ndarray,
        id1: np.ndarray,
        id2: np.ndarray,
        ss: np.ndarray,
        n12: np.ndarray,
        arm1: np.ndarray,
        arm2: np.ndarray,
        x: np.ndarray,
        fx: np.ndarray,
        tq: np.ndarray,
    ) -> None:
        """Rescale the sliding contacts' shear force to the cap; correct force and torque."""
        new = se[:, rows] * (cap[rows] / se_norm[rows])
        old = np.empty((3, rows.size))  # the shear force YADE applied (elastic + damping)
        t0 = time.perf_counter()
        for k, (r, vec) in enumerate(zip(rows.tolist(), new.T.tolist(), strict=True)):
            p = inters[r].phys
            f = p.shearForce
            old[0, k], old[1, k], old[2, k] = f[0], f[1], f[2]
            p.shearElastic = vec
            p.shearForce = vec
            p.isSliding = True
        self.split["contacts"] += time.perf_counter() - t0
        # YADE applied -shearForce on id1 and +shearForce on id2, at the contact point
        d1 = old - new  # correction of the force on id1
        a, b = id1[rows], id2[rows]
        _accumulate(fx, a, d1)
        _accumulate(fx, b, -d1)
        ssr = ss[rows]
        if np.any(ssr):
            k = rows[ssr]
            t = np.cross(n12[:, k].T, d1[:, ssr].T).T
            _accumulate(tq, a[ssr], t * arm1[k])
            _accumulate(tq, b[ssr], t * arm2[k])
        for k in np.flatnonzero(~ssr).tolist():
            # a wall contact: torque on the sphere about its centre (facets are fixed)
            cp = inters[rows[k]].geom.contactPoint
            cpv = np.array([cp[0], cp[1], cp[2]])
            if a[k] < self.n:  # the sphere is id1: +(cp - x1) x d1
                t = np.cross(cpv - x[:, a[k]], d1[:, k])
                _accumulate(tq, a[k : k + 1], t[:, None])
            else:  # the sphere is id2: -(cp - x2) x d1
                t = -np.cross(cpv - x[:, b[k]], d1[:, k])
                _accumulate(tq, b[k : k + 1], t[:, None])
        self.corrections += int(rows.size)

    # ---------------------------------------------------------- apply

    def _apply(self, fx: np.ndarray, tq: np.ndarray | None, walls: bool) -> None:
        """One ``addF`` per sphere with a force (and per facet, after wall forces)."""
        t0 = time.perf_counter()
        forces = self._O.forces
        n = self.n
        fs = fx[:n]
        nz = np.flatnonzero(fs.any(axis=1))
        if nz.size == n:
            list(map(forces.addF, range(n), fs.tolist()))
        elif nz.size:
            list(map(forces.addF, nz.tolist(), fs[nz].tolist()))
        if walls:
            nz = np.flatnonzero(fx[n:].any(axis=1)) + n
            if nz.size:
                list(map(forces.addF, nz.tolist(), fx[nz].tolist()))
        if tq is not None:
            nz = np.flatnonzero(tq.any(axis=1))
            if nz.size:
                list(map(forces.addT, nz.tolist(), tq[nz].tolist()))
        self.split["apply"] += time.perf_counter() - t0


def _accumulate(target: np.ndarray, ids: np.ndarray, values: np.ndarray) -> None:
    """target[ids] += values.T (rows of ``target``, columns of ``values``), summing repeats."""
    size = target.shape[0]
    for c in range(3):
        target[:, c] += np.bincount(ids, weights=values[c], minlength=size)


def _pairs_bruteforce(pts: np.ndarray, cutoff: float, block: int = 256) -> np.ndarray:
    """All pairs (i < j) closer than ``cutoff``, in blocks (numpy only)."""
    out = [np.zeros((0, 2), dtype=np.int64)]
    n = len(pts)
    c2 = cutoff * cutoff
    for s in range(0, n, block):
        a = pts[s : s + block]
        d = a[:, None, :] - pts[None, :, :]
        d2 = np.einsum("ijk,ijk->ij", d, d)
        ii, jj = np.nonzero(d2 < c2)
        ii = ii + s
        keep = jj > ii
        out.append(np.stack([ii[keep], jj[keep]], axis=1))
    return np.concatenate(out)
