"""The cohesion callback: a ``PyRunner`` that adds the cohesion laws to YADE's Hertz–Mindlin.

:class:`CohesionCallback` only orchestrates: it reads the sphere positions in
bulk, hands them to its friction-cap strategy (:mod:`comparison.yade.caps`), adds
the LIGGGHTS mesh-wall contacts and applies the forces with one ``addF`` per
body. Where it sits in the engine list and why: ``docs/yade-cohesion.md``.
Runs inside ``yade`` (imported in :meth:`CohesionCallback.__init__`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from comparison.yade import walls as walls_mod
from comparison.yade.batch import ContactBatch, slide
from comparison.yade.bodies import Bodies, accumulate
from comparison.yade.caps import make_cap
from comparison.yade.contacts import PhysCache
from comparison.yade.facets import FacetContacts
from comparison.yade.model import DEFAULT_SKIN_RADII, ContactModel
from comparison.yade.pairs import VerletPairs


class CohesionCallback:
    """Adds the cohesion forces (and the ``hertz_minus_cohesion`` cap) each step.

    Call it once per step from a PyRunner placed between the InteractionLoop
    and the NewtonIntegrator, and :meth:`before` from one before the loop when
    :attr:`needs_before` (see :func:`comparison.yade.engines.install`).
    :meth:`stats` reports its cost. The spheres are bodies ``0 .. n-1`` and are
    never erased while it runs; facets may be erased.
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
        self.omega = O
        self._coords = utils.coordsAndDisplacements
        #: seconds of ``seconds`` spent reading YADE in bulk (positions, spins),
        #: reading/writing single interactions (``contacts``) and adding forces
        #: (``apply``); the rest is numpy (``compute`` in :meth:`stats`)
        self.split = {"read": 0.0, "contacts": 0.0, "apply": 0.0}
        self.cap = make_cap(self)
        #: "bulk" (YADE's cap), "tan" or "correct" (:mod:`comparison.yade.caps`)
        self.mode = self.cap.mode
        self.bodies = bodies = Bodies.from_scene(
            O, radii, model.restitution, facet_ids=facet_ids, rigid_groups=rigid_groups
        )
        self.n = bodies.n
        self.radius = bodies.radius
        self.cache = (
            PhysCache(O, bodies.n, self.split) if self.mode == "tan" or model.secant_shear else None
        )
        self.pairs = VerletPairs(
            bodies,
            float(DEFAULT_SKIN_RADII * bodies.radius.min() if skin is None else skin),
            law=model.law,
            k=model.k,
            hertz=model.unclip_normal or self.mode == "tan",
            on_rebuild=self.cache.remap if self.cache is not None else None,
        )
        self.skin = self.pairs.skin
        self.facets = FacetContacts(O, bodies, law=model.law, k_wall=model.k_wall)
        #: the spheres' State objects (reading ``states[i].angVel`` costs a third of
        #: ``O.bodies[i].state.angVel``)
        self._states = [O.bodies[i].state for i in range(self.n)]
        #: bodies that exist at the last :meth:`positions` (drops when a facet is erased)
        self.live = -1
        #: True when nothing moves the spheres (no NewtonIntegrator: the frozen-state
        #: tool); the velocities are then read from the bodies every step
        self.positions_frozen = False
        self._x_prev: np.ndarray | None = None
        self._iter_prev = -2
        self._dt_prev = 0.0
        self._v_last: np.ndarray | None = None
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
        self.calls = 0
        self.calls_before = 0
        self.seconds = 0.0
        self.corrections = 0
        self.cohesive_contacts = 0

    @property
    def needs_before(self) -> bool:
        """Whether :meth:`before` must run before each InteractionLoop."""
        return self.cap.needs_before

    # ---------------------------------------------------------- the two hooks

    def __call__(self) -> None:
        """After the InteractionLoop: the strategy's forces, the mesh walls; apply."""
        t0 = time.perf_counter()
        cap = self.cap
        if cap.state_from_before:  # the positions have not moved since before()
            x, v = self._x_before, self._v_last
        else:  # the InteractionLoop moved nothing since before() read them in this step
            x = self._x_before if self._iter_before == self.omega.iter else self.positions()
            v = self.velocities(x) if (cap.needs_velocity or self.mesh_walls) else None
        fx = np.zeros((self.bodies.size, 3))  # one row per body
        tq = np.zeros((self.n, 3)) if (cap.torques or self.mesh_walls) else None
        assert x is not None
        walls = cap.after(x, v, fx, tq)
        if self.mesh_walls:
            assert v is not None and tq is not None
            self._mesh_wall_forces(x, v, fx, tq)
        self.apply(fx, tq, walls)
        self.calls += 1
        self.seconds += time.perf_counter() - t0

    def before(self) -> None:
        """Before the InteractionLoop (:attr:`needs_before`): the strategy's contact writes."""
        t0 = time.perf_counter()
        x = self._x_before = self.positions()
        self._iter_before = self.omega.iter
        self.cap.before(x)
        self.calls_before += 1
        self.seconds += time.perf_counter() - t0

    # ---------------------------------------------------------- mesh walls

    def remove_wall(self, name: str) -> None:
        """Stop computing the contacts of mesh wall ``name`` (e.g. the matrix removed)."""
        if self.mesh_walls.pop(name, None) is not None:
            self._wall_group.remove(name)

    def wall(self, name: str) -> walls_mod.MeshWall:
        """The mesh wall ``name`` (its :attr:`~comparison.yade.walls.MeshWall.force` etc.)."""
        return self.mesh_walls[name][0]

    def _mesh_wall_forces(
        self, x: np.ndarray, v: np.ndarray, fx: np.ndarray, tq: np.ndarray
    ) -> None:
        """The LIGGGHTS mesh contacts of every mesh wall, added to ``fx`` and ``tq``."""
        omega = self.omega
        b = self.bodies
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
        c = group.contacts(xs, b.radius)
        if c.sphere.size == 0:
            group.forces(c, vs, np.zeros((0, 3)), b.radius, b.mass, b.young, b.poisson, dt)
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
        f, t = group.forces(c, vs, spin, b.radius, b.mass, b.young, b.poisson, dt)
        accumulate(fx, c.sphere, f.T)
        accumulate(tq, c.sphere, t.T)

    # ---------------------------------------------------------- state and forces

    def positions(self) -> np.ndarray:
        """Sphere centres as a (3, n) array, read in bulk (the spheres are bodies 0..n-1)."""
        t0 = time.perf_counter()
        n = self.n
        cad = self._coords
        out = np.empty((3, n))
        xs = cad(0)[0]
        self.live = len(xs)  # bodies that exist: it drops when a facet is erased
        out[0] = np.fromiter(xs, float, n)
        out[1] = np.fromiter(cad(1)[0], float, n)
        out[2] = np.fromiter(cad(2)[0], float, n)
        self.split["read"] += time.perf_counter() - t0
        return out

    def velocities(self, x: np.ndarray) -> np.ndarray:
        """v(n − 1/2), the velocity the InteractionLoop used: (x(n) − x(n−1))/dt."""
        omega = self.omega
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

    def slide(self, batch: ContactBatch, x: np.ndarray, fx: np.ndarray, tq: np.ndarray) -> None:
        """Correct the contacts of ``batch`` above their cap (:func:`.batch.slide`)."""
        rows = batch.sliding()
        if rows.size:
            slide(batch, rows, x, fx, tq, self.n, self.split)
            self.corrections += int(rows.size)

    def apply(self, fx: np.ndarray, tq: np.ndarray | None, walls: bool) -> None:
        """One ``addF`` per sphere with a force (and per facet, after wall forces)."""
        t0 = time.perf_counter()
        forces = self.omega.forces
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
            "verlet_rebuilds": self.pairs.rebuilds,
            "skin": self.skin,
            "cap_corrections": self.corrections,
            "cohesive_contacts_last": self.cohesive_contacts,
            "mesh_walls": {
                name: {"contacts_last": w.n_contacts, "rebuilds": w.rebuilds}
                for name, (w, _, _) in self.mesh_walls.items()
            },
        }
