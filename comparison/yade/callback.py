"""The cohesion callback: a ``PyRunner`` that computes every sphere–sphere contact itself.

YADE's collider never pairs two spheres of a scene with a callback
(:func:`comparison.yade.engines.install` gives them a self-avoiding mask), so the
InteractionLoop computes nothing (nor with the facets it is given: YADE never pairs a
sphere with one either). After it, :class:`CohesionCallback` reads every sphere's and
facet's state in one call, runs the compiled pass over its own Verlet pairs
(:func:`comparison.yade.kernel.pair_forces`: Hertz–Mindlin as YADE's, cohesion, the cap
and the shear history of the run), the compiled sphere–facet pass over its own
sphere–facet pairs (:class:`comparison.yade.facet_pass.FacetPass`: YADE's facet geometry
and Hertz–Mindlin), adds the LIGGGHTS mesh-wall contacts, and applies one ``addF`` and
one ``addT`` per sphere (and per facet with a force). No call into YADE is made per
contact. Design: ``docs/yade-cohesion.md``.
Runs inside ``yade`` (imported in :meth:`CohesionCallback.__init__`).
"""

from __future__ import annotations

import array
import gc
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from comparison import laws
from comparison.yade import kernel
from comparison.yade import walls as walls_mod
from comparison.yade.bodies import Bodies, mindlin_coefficients
from comparison.yade.facet_pass import FacetPass
from comparison.yade.model import DEFAULT_SKIN_RADII, ContactModel
from comparison.yade.pairs import VerletPairs, law_constants

#: The multiplier of a pair key: id_i * ID_KEY + id_j (body ids below 2**31).
ID_KEY = 1 << 31
#: With :meth:`CohesionCallback.predict_states`: the calls between two reads of the
#: spheres' state that check the prediction (bit for bit).
PREDICTION_CHECK = 1000


class StateMismatch(RuntimeError):
    """The spheres' state YADE holds is not the one the callback predicted."""


@contextmanager
def no_cycle_collection() -> Iterator[None]:
    """Python's cyclic garbage collector paused for the block (if it was running).

    The block makes one small list per body (the force rows handed to ``addF``), all
    alive until the block ends and then freed by their reference counts: they form no
    cycles. With the collector running, each 700 of them start a collection that finds
    them alive and promotes them, until the oldest generation's full collections (which
    walk every tracked object of the yade process, ~150 000 and more) run within the
    block: at 5 560 spheres these made the lists cost 20x their allocation and the
    callback ~1.5x its cost per sphere at 556 (``bench/scaling.py``).
    """
    was = gc.isenabled()
    if was:
        gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


class PairHistory:
    """Per Verlet pair: the shear history and constants the compiled pass reads and writes.

    Kept across Verlet rebuilds by pair key (:meth:`remap`): a pair new to the list was
    farther apart than r_i + r_j at the last step (the skin guarantees it), so it starts
    with no history.
    """

    def __init__(
        self, bodies: Bodies, model: ContactModel, ids: np.ndarray | None = None
    ) -> None:
        self.bodies = bodies
        self.model = model
        self.n = bodies.n
        #: the body id of each sphere slot (ascending): the keys are body-id pairs, so a
        #: history outlives a renumbering of the slots (spheres inserted or erased)
        self.ids = np.arange(self.n, dtype=np.int64) if ids is None else np.asarray(ids, np.int64)
        self.key = np.zeros(0, dtype=np.int64)
        self._alloc(0)

    def take_over(self, old: PairHistory) -> None:
        """Start from ``old``'s pairs and history (the next :meth:`remap` carries them)."""
        self.key, self.shear, self.normal = old.key, old.shear, old.normal
        self.delta_last, self.live = old.delta_last, old.live

    def _alloc(self, m: int) -> None:
        self.shear = np.zeros((m, 3))
        self.normal = np.zeros((m, 3))
        self.delta_last = np.zeros(m)
        self.live = np.zeros(m, dtype=np.bool_)
        self.out = np.zeros((m, 6))

    def remap(self, pi: np.ndarray, pj: np.ndarray) -> None:
        """The constants of a rebuilt list; its pairs' history carried over by key."""
        old = (self.key, self.shear, self.normal, self.delta_last, self.live)
        # sorted: the list is ordered by (pi, pj) and the ids ascend with the slots
        key = self.ids[pi] * ID_KEY + self.ids[pj]
        self._alloc(key.size)
        old_key = old[0]
        if old_key.size and key.size:
            idx = np.minimum(np.searchsorted(old_key, key), old_key.size - 1)
            same = old_key[idx] == key
            src = idx[same]
            self.shear[same] = old[1][src]
            self.normal[same] = old[2][src]
            self.delta_last[same] = old[3][src]
            self.live[same] = old[4][src]
        self.key = key
        b, model = self.bodies, self.model
        r1, r2 = b.radius[pi], b.radius[pj]
        kno, kso = mindlin_coefficients(b.young[pi], b.poisson[pi], b.young[pj], b.poisson[pj],
                                        laws.equivalent_radius(r1, r2))
        self.kno = np.ascontiguousarray(kno, dtype=float)
        self.kso = np.ascontiguousarray(kso, dtype=float)
        self.mstar = np.ascontiguousarray(laws.equivalent_mass(b.mass[pi], b.mass[pj]), dtype=float)
        law_code, coh = law_constants(model.law, model.k, r1, r2)
        self.law = law_code
        self.coh = np.ascontiguousarray(coh, dtype=float)


class CohesionCallback:
    """Every sphere–sphere and sphere–facet contact and the mesh walls, once per step.

    Call it once per step from a PyRunner placed between the InteractionLoop and the
    NewtonIntegrator (see :func:`comparison.yade.engines.install`). :meth:`stats`
    reports its cost. The spheres are bodies ``0 .. n-1`` and are never erased while it
    runs; facets may be erased after :meth:`remove_facets`.
    """

    #: kept for the engine list: nothing runs before the InteractionLoop any more
    needs_before = False

    def __init__(
        self,
        model: ContactModel,
        radii: Sequence[float],
        *,
        facet_ids: Sequence[int] = (),
        rigid_groups: Sequence[Sequence[int]] = (),
        skin: float | None = None,
        mesh_walls: Sequence[tuple[walls_mod.MeshWall, int | None]] = (),
        sphere_ids: Sequence[int] | None = None,
    ) -> None:
        from yade import O, utils

        kernel.require_compiled("cohesion callback")
        self.model = model
        self.omega = O
        self._coords = utils.coordsAndDisplacements
        try:  # one call for every sphere's state (YADE built with MPI, as Debian's)
            from yade.wrapper import Subdomain

            self._bulk: Any = Subdomain().getStateValuesFromIds
        except (ImportError, AttributeError):
            self._bulk = None
        #: seconds of ``seconds`` spent reading YADE (positions, spins: ``read``),
        #: adding forces (``apply``), in the compiled pair pass (``kernel``) and in the
        #: sphere–facet pass (``facets``); the rest is numpy (``compute`` in :meth:`stats`)
        self.split = {"read": 0.0, "apply": 0.0, "kernel": 0.0, "facets": 0.0}
        self.bodies = bodies = Bodies.from_scene(
            O, radii, model.restitution, facet_ids=facet_ids, rigid_groups=rigid_groups,
            ids=sphere_ids,
        )  # fmt: skip
        self.n = bodies.n
        #: the body id of each sphere slot (ascending; ``0 .. n-1`` in the harness)
        self.sphere_ids = np.arange(self.n, dtype=np.int64) if sphere_ids is None else (
            np.asarray(sphere_ids, dtype=np.int64)
        )
        self._sphere_id_list = [int(i) for i in self.sphere_ids]
        self._contiguous = bool(self.n == 0 or self.sphere_ids[-1] == self.n - 1)
        self.radius = bodies.radius
        self.history = PairHistory(bodies, model, self.sphere_ids)
        self.pairs = VerletPairs(
            bodies,
            float(DEFAULT_SKIN_RADII * bodies.radius.min() if skin is None else skin),
            on_rebuild=self.history.remap,
        )
        self.skin = self.pairs.skin
        #: YADE's facets, whose contacts the callback computes (``--surfaces stl``)
        self.facets = FacetPass.from_scene(O, bodies, model, bodies.facet_ids, self.skin)
        self._cap_kind = kernel.CAP_REDUCED if model.cap == "hertz_minus_cohesion" else (
            kernel.CAP_HERTZ
        )
        self._history_rule = (
            kernel.HISTORY_SECANT if model.secant_shear else kernel.HISTORY_INCREMENTAL
        )
        #: the spheres' State objects (reading ``states[i].angVel`` costs a third of
        #: ``O.bodies[i].state.angVel``)
        self._states = [O.bodies[i].state for i in self._sphere_id_list]
        self._facet_states = [O.bodies[int(f)].state for f in self.facets.ids]
        #: the bodies of the bulk read: the spheres, then the facets
        self._ids = self._sphere_id_list + [int(f) for f in self.facets.ids]
        #: :meth:`predict_states`: on, the next call's (x, v, ω) if known, the check period,
        #: the calls that read no sphere, NewtonIntegrator's gravity, the spheres' mass
        #: (n, 1), inertia (n, 3) and whether each is dynamic
        self._predicting = False
        self._predicted: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._check_every = PREDICTION_CHECK
        self.predicted_calls = 0
        self._gravity = np.zeros(3)
        self._mass = np.ones((self.n, 1))
        self._inertia = np.ones((self.n, 3))
        self._dynamic = np.ones(self.n, dtype=np.bool_)
        #: the facets' centres, velocities and spins (F, 3) at the last :meth:`state`
        self.facet_x = self.facet_v = self.facet_w = np.zeros((self.facets.ids.size, 3))
        #: kept for the frozen-state tool (the velocities are always read from the bodies)
        self.positions_frozen = False
        #: True: the first call makes no shear increment (a contact scenario's step 0,
        #: as LIGGGHTS's setup force)
        self.skip_first_increment = False
        #: LIGGGHTS mesh walls: (wall, anchor facet id or None, anchor position at start)
        self.mesh_walls: dict[str, tuple[walls_mod.MeshWall, int | None, np.ndarray]] = {}
        for wall, anchor in mesh_walls:
            p0 = np.zeros(3)
            if anchor is not None:
                p = O.bodies[anchor].state.pos
                p0 = np.array([p[0], p[1], p[2]]) - wall.offset
            self.mesh_walls[wall.name] = (wall, anchor, p0)
        #: the walls evaluated together, one compiled pass per step (:meth:`MeshGroup.step`)
        self._wall_group = walls_mod.MeshGroup([w for w, _, _ in self.mesh_walls.values()])
        self.calls = 0
        self.seconds = 0.0
        self.cohesive_contacts = 0
        self.touching = 0
        self.sliding = 0

    def adopt_interactions(self) -> int:
        """Take over YADE's sphere–sphere and sphere–facet interactions: their shear
        history, then erase them.

        Called once when the callback is installed (a bed packed with plain Hertz–Mindlin,
        then a law switched on): each real contact's ``shearElastic``, normal and overlap
        become its Verlet pair's history, and every sphere–sphere interaction and every
        one of a sphere with one of :attr:`facets`, real or potential, is erased, so that
        YADE computes none of them again. Returns the number of contacts adopted.
        """
        omega = self.omega
        slot = {int(b): k for k, b in enumerate(self._sphere_id_list)}
        rows: list[tuple[int, int, float, float, float, float, float, float, float]] = []
        facet_rows: list[tuple[int, int, float, tuple[float, ...], tuple[float, ...]]] = []
        erase: list[tuple[int, int]] = []
        facet_set = set(self.facets.ids.tolist())
        for inter in omega.interactions.all(onlyReal=False):
            a, b = inter.id1, inter.id2
            sa, sb = slot.get(a), slot.get(b)
            if (sa is None) != (sb is None) and (a if sa is None else b) in facet_set:
                erase.append((a, b))
                if inter.isReal:  # YADE's facet contacts have the facet as id1
                    g, p = inter.geom, inter.phys
                    s, nv = p.shearElastic, g.normal
                    sphere_slot = sb if sa is None else sa
                    facet_rows.append((sphere_slot, a if sa is None else b, g.penetrationDepth,
                                       (s[0], s[1], s[2]), (nv[0], nv[1], nv[2])))  # fmt: skip
                continue
            if sa is None or sb is None:
                continue
            erase.append((a, b))
            if inter.isReal:
                g, p = inter.geom, inter.phys
                s, nv = p.shearElastic, g.normal
                i, j = (sa, sb) if sa < sb else (sb, sa)
                sign = 1.0 if sa < sb else -1.0  # the history is stored from i to j
                rows.append((i, j, g.penetrationDepth, sign * s[0], sign * s[1], sign * s[2],
                             sign * nv[0], sign * nv[1], sign * nv[2]))  # fmt: skip
        for a, b in erase:
            omega.interactions.erase(a, b)
        if erase:
            # erase() only resets an interaction: it stays as a potential one, and the
            # InteractionLoop makes it real again while the bounds overlap (the collider
            # drops only potential interactions whose bounds have separated). Drop every
            # potential interaction now: install() makes a new collider, whose first
            # (full) sort creates again the ones its masks allow.
            omega.interactions.eraseNonReal()
        adopted = 0
        if facet_rows:
            x = self.state()[0]
            adopted = self.facets.adopt(facet_rows, x, self.facet_x)
        if not rows:
            return adopted
        self.pairs.rebuild(np.ascontiguousarray(self.positions().T))
        h = self.history
        arr = np.asarray(rows, dtype=float)
        ids = self.sphere_ids
        key = ids[arr[:, 0].astype(np.int64)] * ID_KEY + ids[arr[:, 1].astype(np.int64)]
        idx = np.minimum(np.searchsorted(h.key, key), max(h.key.size - 1, 0))
        found = (h.key.size > 0) & (h.key[idx] == key) & (arr[:, 2] > 0.0)
        r = idx[found]
        h.delta_last[r] = arr[found, 2]
        h.shear[r] = arr[found, 3:6]
        h.normal[r] = arr[found, 6:9]
        h.live[r] = True
        return adopted + int(found.sum())

    # ---------------------------------------------------------- the hook

    def __call__(self) -> None:
        """After the InteractionLoop: the pairs, the facets, the mesh walls; apply."""
        t0 = time.perf_counter()
        x, v, w = self._step_state()
        n = self.n
        fx = np.zeros((n, 3))  # one row per sphere
        tq = np.zeros((n, 3))
        self.pairs.update(x)
        h = self.history
        tk = time.perf_counter()
        if self.pairs.pi.size:
            model = self.model
            self.touching = kernel.pair_forces(
                x, v, w, self.radius, self.pairs.pi, self.pairs.pj, h.kno, h.kso, h.mstar,
                h.coh, h.law, model.beta, model.beta, model.friction, self._cap_kind,
                not model.unclip_normal, self._history_rule, model.ratcheting, self.omega.dt,
                self.skip_first_increment and self.calls == 0,
                h.shear, h.normal, h.delta_last, h.live, fx, tq, h.out,
            )  # fmt: skip
            self.cohesive_contacts = int(np.count_nonzero(h.out[:, 1]))
            self.sliding = int(np.count_nonzero(h.out[:, 4]))
        else:
            self.touching = self.cohesive_contacts = self.sliding = 0
        self.split["kernel"] += time.perf_counter() - tk
        ff = ft = None
        if self.facets.ids.size:
            tk = time.perf_counter()
            ff, ft = self.facets.forces(
                x, v, w, self.facet_x, self.facet_v, self.facet_w, self.omega.dt,
                self.skip_first_increment and self.calls == 0, fx, tq,
            )  # fmt: skip
            self.split["facets"] += time.perf_counter() - tk
        if self.mesh_walls:
            self._mesh_wall_forces(x, v, w, fx, tq)
        self.apply(fx, tq, ff, ft)
        if self._predicting:
            self._predicted = self._advance(x, v, w, fx, tq)
        self.calls += 1
        self.seconds += time.perf_counter() - t0

    # ---------------------------------------------------------- predicted states

    def predict_states(self, check_every: int = PREDICTION_CHECK) -> None:
        """From now on compute each step's sphere states instead of reading them.

        After applying its forces the callback advances the spheres as YADE 2023.02a's
        NewtonIntegrator (damping 0) then does: v += dt (F/m + g) and ω += dt T/I per
        component, x += v dt (a sphere that is not dynamic keeps v and ω) — the same
        floating-point operations, so the next call's state is YADE's bit for bit as long
        as the callback's forces are the only ones on the spheres and nothing else
        changes a state; the call then reads only the facets. Every ``check_every``
        calls it reads the spheres all the same and raises :class:`StateMismatch` if one
        bit differs. After changing a sphere's state (or ``dynamic``) from Python, call
        :meth:`invalidate`. For a scene whose engines are set: NewtonIntegrator without
        damping, no periodic cell, no clump, no sphere with some but not all of its
        degrees of freedom blocked (one that is not dynamic, all of them blocked, is
        followed) (else ValueError).
        """
        omega = self.omega
        newton = [e for e in omega.engines if type(e).__name__ == "NewtonIntegrator"]
        problems = []
        if len(newton) != 1:
            problems.append(f"{len(newton)} NewtonIntegrators")
        elif newton[0].damping != 0.0:
            problems.append(f"NewtonIntegrator damping {newton[0].damping}")
        if omega.periodic:
            problems.append("a periodic cell")
        for i in self._sphere_id_list:
            b = omega.bodies[i]
            # not dynamic (every DOF blocked): v and ω kept, x += v dt, as predicted
            if (b.state.blockedDOFs and b.dynamic) or b.isClump or b.isClumpMember:
                problems.append(f"body {i} has some of its DOFs blocked or is in a clump")
                break
        if problems:
            raise ValueError("cannot predict the sphere states: " + ", ".join(problems))
        g = newton[0].gravity
        self._gravity = np.array([g[0], g[1], g[2]], dtype=float)
        states = [omega.bodies[i].state for i in self._sphere_id_list]
        self._mass = np.array([st.mass for st in states], dtype=float).reshape(-1, 1)
        self._inertia = np.array([[st.inertia[0], st.inertia[1], st.inertia[2]]
                                  for st in states], dtype=float).reshape(-1, 3)  # fmt: skip
        self._check_every = max(1, int(check_every))
        self._predicting = True
        self.invalidate()

    def invalidate(self) -> None:
        """Read the spheres' state at the next call (a script changed one, or ``dynamic``)."""
        self._predicted = None
        if self._predicting:
            bodies = self.omega.bodies
            self._dynamic = np.array([bodies[i].dynamic for i in self._sphere_id_list],
                                     dtype=np.bool_)  # fmt: skip

    def _advance(
        self, x: np.ndarray, v: np.ndarray, w: np.ndarray, fx: np.ndarray, tq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The spheres' x(n+1), v(n+1/2), ω(n+1/2) after YADE's NewtonIntegrator."""
        dt = self.omega.dt
        nv = v + dt * (fx / self._mass + self._gravity)
        nw = w + dt * (tq / self._inertia)
        if not self._dynamic.all():
            nv[~self._dynamic] = v[~self._dynamic]
            nw[~self._dynamic] = w[~self._dynamic]
        return x + nv * dt, nv, nw

    def _step_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """This call's sphere states: the prediction, or read (and checked against it)."""
        pred, self._predicted = self._predicted, None
        if pred is not None and self.calls % self._check_every:
            if self.facets.ids.size:
                t0 = time.perf_counter()
                self._read_facets()
                self.split["read"] += time.perf_counter() - t0
            self.predicted_calls += 1
            return pred
        x, v, w = self.state()
        if pred is not None:
            for name, want, got in zip("xvw", pred, (x, v, w), strict=True):
                if not np.array_equal(want, got):
                    worst = int(np.argmax(np.abs(want - got).max(axis=1)))
                    raise StateMismatch(
                        f"step {self.omega.iter}: sphere body {self._sphere_id_list[worst]}'s "
                        f"{ {'x': 'position', 'v': 'velocity', 'w': 'spin'}[name]} is "
                        f"{got[worst].tolist()} in YADE, the callback predicted "
                        f"{want[worst].tolist()}: something besides the callback moved the "
                        "spheres or added forces to them (after changing a state from Python "
                        "call invalidate())"
                    )
        return x, v, w

    def _read_facets(self) -> None:
        """The facets' centres, velocities and spins into :attr:`facet_x` etc. (bulk,
        else one pass over their States)."""
        nf = self.facets.ids.size
        if self._bulk is not None:
            a = np.frombuffer(array.array("d", self._bulk(self._ids[self.n:])), float)
            a = a.reshape(nf, 13)
        else:
            a = np.asarray([(*st.pos, *st.vel, *st.angVel) for st in self._facet_states],
                           dtype=float).reshape(nf, 9)  # fmt: skip
        self._keep_facets(a)

    def _keep_facets(self, rows: np.ndarray) -> None:
        """:attr:`facet_x`, :attr:`facet_v`, :attr:`facet_w` from rows (x, v, ω, ...)."""
        self.facet_x = np.ascontiguousarray(rows[:, 0:3])
        self.facet_v = np.ascontiguousarray(rows[:, 3:6])
        self.facet_w = np.ascontiguousarray(rows[:, 6:9])

    # ---------------------------------------------------------- walls

    def remove_facets(self, facet_ids: Sequence[int]) -> None:
        """Stop computing the contacts of facets ``facet_ids`` (call it before erasing them)."""
        self.facets.remove(facet_ids)
        self._facet_states = [self.omega.bodies[int(f)].state for f in self.facets.ids]
        self._ids = self._sphere_id_list + [int(f) for f in self.facets.ids]

    def refresh(self, sphere_ids: Sequence[int], radii: Sequence[float]) -> None:
        """The spheres are now bodies ``sphere_ids`` (ascending), of radii ``radii``.

        For a scene whose spheres are inserted or erased while it runs (the public engine,
        :mod:`comparison.yade.script`): the sphere constants are read again and every pair
        of spheres that are still there keeps its shear history (the keys are body ids);
        the Verlet list is rebuilt at the next call. Not with the callback's own facets.
        """
        if self.facets.ids.size:
            raise ValueError("refresh() works without the callback's facets only")
        self._predicting, self._predicted = False, None  # other spheres: predict_states again
        omega = self.omega
        old = self.history
        self.bodies = bodies = Bodies.from_scene(
            omega, radii, self.model.restitution, ids=sphere_ids
        )
        self.n = bodies.n
        self.sphere_ids = np.asarray(sphere_ids, dtype=np.int64)
        self._sphere_id_list = [int(i) for i in self.sphere_ids]
        self._contiguous = bool(self.sphere_ids[-1] == self.n - 1)
        self.radius = bodies.radius
        self.history = PairHistory(bodies, self.model, self.sphere_ids)
        self.history.take_over(old)
        self.pairs = VerletPairs(bodies, self.skin, on_rebuild=self.history.remap)
        self.facets = FacetPass.from_scene(omega, bodies, self.model, (), self.skin)
        self._states = [omega.bodies[i].state for i in self._sphere_id_list]
        self._ids = list(self._sphere_id_list)

    def remove_wall(self, name: str) -> None:
        """Stop computing the contacts of mesh wall ``name`` (e.g. the matrix removed)."""
        if self.mesh_walls.pop(name, None) is not None:
            self._wall_group.remove(name)

    def wall(self, name: str) -> walls_mod.MeshWall:
        """The mesh wall ``name`` (its :attr:`~comparison.yade.walls.MeshWall.force` etc.)."""
        return self.mesh_walls[name][0]

    def _mesh_wall_forces(
        self, xs: np.ndarray, vs: np.ndarray, w: np.ndarray, fx: np.ndarray, tq: np.ndarray
    ) -> None:
        """The LIGGGHTS mesh contacts of every mesh wall, added to ``fx`` and ``tq``."""
        omega = self.omega
        b = self.bodies
        # a contact scenario's step 0 makes no shear increment (LIGGGHTS's setup force)
        dt = 0.0 if self.skip_first_increment and self.calls == 0 else omega.dt
        for wall, anchor, p0 in self.mesh_walls.values():
            if anchor is not None:
                s = omega.bodies[anchor].state
                p, u = s.pos, s.vel
                wall.offset = np.array([p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]])
                wall.velocity = np.array([u[0], u[1], u[2]])
        self._wall_group.step(xs, vs, w, b.radius, b.mass, b.young, b.poisson, dt, fx, tq)

    # ---------------------------------------------------------- state and forces

    def positions(self) -> np.ndarray:
        """Sphere centres as a (3, n) array (the spheres are bodies 0..n-1)."""
        return np.ascontiguousarray(self.state()[0].T)

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x(n), v(n − 1/2) and ω(n − 1/2) of every sphere, (n, 3) each, in one YADE call.

        The facets' are read in the same call into :attr:`facet_x`, :attr:`facet_v`,
        :attr:`facet_w`. ``Subdomain.getStateValuesFromIds`` (Debian's YADE is built
        with MPI) returns 13 floats per body (position, velocity, spin, orientation);
        without it, the
        positions come in bulk per axis and v, ω from one pass over the States. The
        velocities are read, not derived from the positions: (x(n) − x(n−1))/dt loses
        their last digits to the positions' (10^-12 of the force in a contact at rest).
        """
        t0 = time.perf_counter()
        n = self.n
        nf = len(self._ids) - n
        if self._bulk is not None or not self._contiguous:
            flat = self._bulk(self._ids) if self._bulk is not None else self._one_by_one()
            # array.array unpacks a list of floats in C: 2/3 of np.fromiter's time
            a = np.frombuffer(array.array("d", flat), float).reshape(n + nf, 13)
            x = np.ascontiguousarray(a[:n, 0:3])
            v = np.ascontiguousarray(a[:n, 3:6])
            w = np.ascontiguousarray(a[:n, 6:9])
            if nf:
                self._keep_facets(a[n:])
        else:
            cad = self._coords
            x = np.empty((n, 3))
            for axis in range(3):
                x[:, axis] = np.fromiter(cad(axis)[0], float, n)
            vals: list[float] = []
            add = vals.extend
            for st in self._states:
                u = st.vel
                r = st.angVel
                add((u[0], u[1], u[2], r[0], r[1], r[2]))
            both = np.asarray(vals, dtype=float).reshape(n, 6)
            v = np.ascontiguousarray(both[:, :3])
            w = np.ascontiguousarray(both[:, 3:])
            if nf:
                self._read_facets()
        self.split["read"] += time.perf_counter() - t0
        return x, v, w

    def _one_by_one(self) -> list[float]:
        """13 floats per body of :attr:`_ids`, as the bulk read gives them (x, v, ω, q)."""
        out: list[float] = []
        add = out.extend
        for st in self._states + self._facet_states:
            p, u, r = st.pos, st.vel, st.angVel
            add((p[0], p[1], p[2], u[0], u[1], u[2], r[0], r[1], r[2], 0.0, 0.0, 0.0, 1.0))
        return out

    def apply(
        self,
        fx: np.ndarray,
        tq: np.ndarray,
        ff: np.ndarray | None = None,
        ft: np.ndarray | None = None,
    ) -> None:
        """One ``addF`` and one ``addT`` per sphere with a force, and per facet with one
        (``ff``, ``ft``: (F, 3) in the order of ``facets.ids``).

        The force rows go to YADE as Python lists of three floats (``tolist``), one per
        body, with Python's cyclic garbage collector paused (:func:`no_cycle_collection`).
        """
        with no_cycle_collection():
            self._apply(fx, tq, ff, ft)

    def _apply(
        self,
        fx: np.ndarray,
        tq: np.ndarray,
        ff: np.ndarray | None,
        ft: np.ndarray | None,
    ) -> None:
        t0 = time.perf_counter()
        forces = self.omega.forces
        n = self.n
        fs = fx[:n]
        nz = np.flatnonzero(fs.any(axis=1))
        every = self._sphere_id_list if not self._contiguous else range(n)
        if nz.size == n:
            list(map(forces.addF, every, fs.tolist()))
        elif nz.size:
            list(map(forces.addF, self.sphere_ids[nz].tolist(), fs[nz].tolist()))
        if ff is not None and ft is not None:
            nz = np.flatnonzero(ff.any(axis=1))
            if nz.size:
                ids = self.facets.ids[nz].tolist()
                list(map(forces.addF, ids, ff[nz].tolist()))
                list(map(forces.addT, ids, ft[nz].tolist()))
        nz = np.flatnonzero(tq.any(axis=1))
        if nz.size == n:
            list(map(forces.addT, every, tq.tolist()))
        elif nz.size:
            list(map(forces.addT, self.sphere_ids[nz].tolist(), tq[nz].tolist()))
        self.split["apply"] += time.perf_counter() - t0

    # ---------------------------------------------------------- what it measures

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(i, j, overlap) of the sphere pairs in contact at the last call."""
        live = self.history.live
        return self.pairs.pi[live], self.pairs.pj[live], self.history.delta_last[live]

    def pair_state(self, body: int) -> list[float]:
        """Sphere ``body``'s contacts with spheres and facets: count, Σ|normalForce| (YADE's,
        clipped), Σ|elastic shear|, Σ|shear force|, whether one slides (the contact
        scenarios)."""
        h, pairs = self.history, self.pairs
        rows = np.flatnonzero(h.live & ((pairs.pi == body) | (pairs.pj == body)))
        out = h.out[rows]
        fc = self.facets.state_of(body)
        return [int(rows.size) + fc[0], float(out[:, 5].sum()) + fc[1],
                float(out[:, 2].sum()) + fc[2], float(out[:, 3].sum()) + fc[3],
                max(int(out[:, 4].max()) if rows.size else 0, int(fc[4]))]  # fmt: skip

    def facet_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(sphere, facet id) of the sphere–facet pairs in contact at the last call."""
        return self.facets.contacts()

    def stats(self) -> dict[str, Any]:
        """Calls, wall time spent, Verlet rebuilds, contacts.

        (No CPU clock: ``time.thread_time`` costs ~10 µs a call on this kind of
        virtual machine, a fifth of a small job's step.)
        """
        return {
            "calls": self.calls,
            "seconds": self.seconds,
            "us_per_call": 1e6 * self.seconds / self.calls if self.calls else None,
            "compiled": kernel.COMPILED,
            "split_seconds": {
                **self.split,
                "compute": self.seconds - sum(self.split.values()),
            },
            "predicted_calls": self.predicted_calls,
            "verlet_rebuilds": self.pairs.rebuilds,
            "skin": self.skin,
            "facet_contacts_last": self.facets.touching,
            "facet_rebuilds": self.facets.rebuilds,
            "contacts_last": self.touching,
            "sliding_last": self.sliding,
            "cohesive_contacts_last": self.cohesive_contacts,
            "mesh_walls": {
                name: {"contacts_last": w.n_contacts, "rebuilds": w.rebuilds}
                for name, (w, _, _) in self.mesh_walls.items()
            },
        }
