"""The friction-cap strategies of the cohesion callback, one class per way of capping.

Every strategy has the :class:`FrictionCap` interface: :meth:`~FrictionCap.before`
runs before YADE's InteractionLoop, :meth:`~FrictionCap.after` after it and adds
its forces. :class:`YadeCap` leaves the cap to YADE (``hertz``, or no cohesion);
:class:`TanCap` and :class:`CorrectCap` apply ``hertz_minus_cohesion`` by setting
each contact's tan(phi) before the loop or by correcting it after (the two modes:
``docs/yade-cohesion.md``). :func:`make_cap` picks one for a model.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from comparison import laws
from comparison.yade.batch import ContactBatch
from comparison.yade.bodies import accumulate
from comparison.yade.model import ContactModel

if TYPE_CHECKING:
    from comparison.yade.bodies import Bodies
    from comparison.yade.contacts import PhysCache
    from comparison.yade.facets import FacetContacts
    from comparison.yade.pairs import VerletPairs


class CapHost(Protocol):
    """What a cap uses of the callback that owns it (:class:`~comparison.yade.callback.
    CohesionCallback` is one): its state and its three shared steps."""

    model: ContactModel
    #: YADE's ``O``
    omega: Any
    bodies: Bodies
    pairs: VerletPairs
    facets: FacetContacts
    cache: PhysCache | None
    #: bodies that exist at the last positions read
    live: int
    #: sphere–sphere contacts with cohesion in the last step
    cohesive_contacts: int
    #: seconds spent reading and writing YADE, by kind
    split: dict[str, float]

    def velocities(self, x: np.ndarray) -> np.ndarray:
        """v(n − 1/2) of the spheres at positions ``x``."""

    def slide(self, batch: ContactBatch, x: np.ndarray, fx: np.ndarray, tq: np.ndarray) -> None:
        """Correct the contacts of ``batch`` above their cap: forces into ``fx``, torques ``tq``."""

    def apply(self, fx: np.ndarray, tq: np.ndarray | None, walls: bool) -> None:
        """Add ``fx`` (and ``tq``) to YADE's force container."""


def reduced_cap(mu: Any, fhm: np.ndarray, fcoh: np.ndarray, *, unclip: bool) -> np.ndarray:
    """mu |F_HM − F_coh| (LIGGGHTS ``tangential_reduce``), F_HM as applied (clipped or not)."""
    applied = fhm if unclip else np.maximum(fhm, 0.0)
    return np.asarray(laws.coulomb_cap(mu, applied, fcoh, "hertz_minus_cohesion"))


class FrictionCap(Protocol):
    """How the callback applies the particle friction cap."""

    #: "bulk", "tan" or "correct"
    mode: str
    #: whether :meth:`before` has work (the callback then runs before the loop too)
    needs_before: bool
    #: whether :meth:`after` needs v(n − 1/2) of the positions it gets
    needs_velocity: bool
    #: whether :meth:`after` gets the positions and velocities :meth:`before` read
    state_from_before: bool
    #: whether :meth:`after` adds torques
    torques: bool

    def before(self, x: np.ndarray) -> None:
        """Before the InteractionLoop, at the positions ``x`` it will use."""

    def after(
        self, x: np.ndarray, v: np.ndarray | None, fx: np.ndarray, tq: np.ndarray | None
    ) -> bool:
        """After the loop: add forces to ``fx`` (body rows), torques to ``tq`` (sphere rows).

        Returns whether any facet row of ``fx`` got a force.
        """


class YadeCap:
    """YADE's own Mohr–Coulomb cap: the callback adds cohesion (and unclipping) in bulk."""

    mode = "bulk"
    state_from_before = False
    torques = False

    def __init__(self, cb: CapHost) -> None:
        self.cb = cb
        model = cb.model
        self.needs_before = model.secant_shear
        self.needs_velocity = model.unclip_normal

    def before(self, x: np.ndarray) -> None:
        """Secant shear only; the forces come after the loop."""
        cb = self.cb
        assert cb.cache is not None
        pairs = cb.pairs
        delta = pairs.overlaps(x)
        live = cb.cache.live(delta, pairs.pi, pairs.pj, pairs.rsum)
        cb.cache.write(live, delta, None, secant=True)

    def after(
        self, x: np.ndarray, v: np.ndarray | None, fx: np.ndarray, tq: np.ndarray | None
    ) -> bool:
        cb = self.cb
        model = cb.model
        unclip = model.unclip_normal
        if model.k > 0.0 or unclip:
            step = cb.pairs.step(x, v, fx, unclip=unclip)
            cb.cohesive_contacts = step.touching if step is not None else 0
        if (model.k_wall > 0.0 or unclip) and cb.bodies.facet_ids:
            return cb.facets.forces(v, fx, cb.live, unclip=unclip)
        return False


class TanCap:
    """``hertz_minus_cohesion`` through YADE's own cap: each contact's tan(phi) before the loop.

    YADE caps a contact at tan(phi)·|F_n| with F_n its (clipped) Hertz + damping
    force, known before the loop (the overlap and v(n − 1/2) come from the
    positions): tan(phi) = mu |F_HM − F_coh| / F_n makes it LIGGGHTS's cap, with
    YADE's exact sliding and sticking branches. A contact that starts in the step
    has no interaction yet: :meth:`after` caps it by correction.
    """

    mode = "tan"
    needs_before = True
    needs_velocity = True
    state_from_before = True
    torques = True

    def __init__(self, cb: CapHost) -> None:
        self.cb = cb
        self._pending: tuple[Any, ...] | None = None

    def before(self, x: np.ndarray) -> None:
        cb = self.cb
        model = cb.model
        cache = cb.cache
        assert cache is not None
        v = cb.velocities(x)
        fx = np.zeros((cb.bodies.size, 3))
        step = cb.pairs.step(x, v, fx, unclip=model.unclip_normal, hertz=True)
        cb.cohesive_contacts = step.touching if step is not None else 0
        cb.apply(fx, None, False)  # the ForceResetter has run: add the forces now
        self._pending = None
        if step is None:
            return
        assert step.fhm is not None and step.fcoh is not None
        delta = step.delta
        pairs = cb.pairs
        live = cache.live(delta, pairs.pi, pairs.pj, pairs.rsum)
        rows = np.flatnonzero(delta > 0.0)
        fhm = step.fhm[rows]
        fpos = np.maximum(fhm, 0.0)  # YADE's |normal force|
        cap = reduced_cap(model.friction, fhm, step.fcoh[rows], unclip=model.unclip_normal)
        tan = np.divide(cap, fpos, out=np.zeros_like(cap), where=fpos > 0.0)
        known = np.zeros(delta.size, dtype=bool)
        known[live] = True
        cache.write(live, delta, tan[known[rows]].tolist(), secant=model.secant_shear)
        new = np.flatnonzero(~known[rows])
        if new.size:
            sel = rows[new]
            self._pending = (x, sel, cap[new], delta[sel], step.dv[:, sel] / step.dist[sel])

    def after(
        self, x: np.ndarray, v: np.ndarray | None, fx: np.ndarray, tq: np.ndarray | None
    ) -> bool:
        cb = self.cb
        assert tq is not None
        pending, self._pending = self._pending, None
        if pending is not None:
            self._cap_new(pending, fx, tq)
        if cb.model.unclip_normal and cb.bodies.facet_ids:
            # YADE's facet contacts: their geometry exists now
            return cb.facets.forces(v, fx, cb.live, unclip=True)
        return False

    def _cap_new(self, pending: tuple[Any, ...], fx: np.ndarray, tq: np.ndarray) -> None:
        """Cap the contacts that started in this step, by correction."""
        cb = self.cb
        cache = cb.cache
        assert cache is not None
        x, sel, cap, delta, n_ji = pending
        interactions = cb.omega.interactions
        pi, pj = cb.pairs.pi[sel], cb.pairs.pj[sel]
        inters: list[Any] = []
        rows: list[int] = []
        ids: list[int] = []
        shear: list[float] = []
        t0 = time.perf_counter()
        for k, (i, j) in enumerate(zip(pi.tolist(), pj.tolist(), strict=True)):
            if not interactions.has(i, j):
                continue
            inter = interactions[i, j]
            if not inter.isReal:
                continue
            cache.store(int(sel[k]), inter.phys)
            e = inter.phys.shearElastic
            inters.append(inter)
            rows.append(k)
            ids.extend((inter.id1, inter.id2))
            shear.extend((e[0], e[1], e[2]))
        cb.split["contacts"] += time.perf_counter() - t0
        if not inters:
            return
        m = len(inters)
        r = np.asarray(rows, dtype=np.int64)
        ab = np.asarray(ids, dtype=np.int64).reshape(m, 2)
        id1, id2 = ab[:, 0], ab[:, 1]
        # n_ji points from j to i (pair order); ScGeom's normal from id1 to id2
        flip = np.where(id1 == pi[r], -1.0, 1.0)
        d = delta[r]
        radius = cb.bodies.radius
        batch = ContactBatch(
            interactions=inters,
            id1=id1,
            id2=id2,
            normal=n_ji[:, r] * flip,
            arm1=radius[id1] - 0.5 * d,
            arm2=radius[id2] - 0.5 * d,
            shear=np.asarray(shear).reshape(m, 3).T,
            sphere_pair=np.ones(m, dtype=bool),
            cap=cap[r],
        )
        cb.slide(batch, x, fx, tq)


class CorrectCap:
    """``hertz_minus_cohesion`` after the loop, on every capped interaction (walls included).

    Where |shearElastic| > cap the elastic and total shear force are rescaled to
    the cap and the difference is added to the force and torque YADE applied.
    Needed with wall cohesion, whose cap YADE cannot know before the loop.
    """

    mode = "correct"
    needs_before = False
    needs_velocity = True
    state_from_before = False
    torques = True

    def __init__(self, cb: CapHost) -> None:
        self.cb = cb

    def before(self, x: np.ndarray) -> None:
        raise RuntimeError("CorrectCap has no work before the InteractionLoop")

    def after(
        self, x: np.ndarray, v: np.ndarray | None, fx: np.ndarray, tq: np.ndarray | None
    ) -> bool:
        """Cohesion and the cap mu |F_HM − F_coh| on every interaction of a capped contact."""
        cb = self.cb
        assert tq is not None
        bodies, model, facets_mod = cb.bodies, cb.model, cb.facets
        n = bodies.n
        facets = bodies.facet_set
        inters: list[Any] = []
        ids: list[int] = []
        shear: list[float] = []
        wall_rows: list[int] = []
        wall_geo: list[float] = []
        keep, add_ids, add_shear = inters.append, ids.extend, shear.extend
        for inter in cb.omega.interactions:
            a = inter.id1
            b = inter.id2
            if a >= n or b >= n:
                if not (a in facets or b in facets):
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
            cb.cohesive_contacts = 0
            return True
        assert v is not None
        ab = np.asarray(ids, dtype=np.int64).reshape(m, 2)
        id1, id2 = ab[:, 0], ab[:, 1]
        fcoh = np.zeros(m)
        fhm = np.zeros(m)  # Hertz + damping as LIGGGHTS (unclipped)
        mu = np.full(m, model.friction)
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
            r1, r2 = bodies.radius[i], bodies.radius[j]
            delta = r1 + r2 - dist
            nn = dv / dist
            n12[:, s] = nn
            arm1[s] = r1 - 0.5 * delta
            arm2[s] = r2 - 0.5 * delta
            if model.k > 0.0:
                fcoh[s] = laws.cohesion_force(model.law, model.k, delta, r1, r2)
            approach = np.einsum("ij,ij->j", v[:, i] - v[:, j], nn)
            fhm[s] = bodies.hertz(delta, approach, *bodies.pair_terms(i, j))
        if w.size:
            gm = np.asarray(wall_geo).reshape(-1, 4).T
            n12[:, w] = gm[1:]
            fcoh[w] = facets_mod.cohesion(gm[0], id1[w], id2[w])
            fhm[w] = facets_mod.hertz(gm[0], gm[1:], id1[w], id2[w], v)
            mu[w] = model.mu_wall
        cb.cohesive_contacts = int(np.count_nonzero(fcoh))
        unclip = model.unclip_normal
        # normal forces added here, positive repulsive: -F_coh and the clipped part
        fn = -fcoh + (np.minimum(fhm, 0.0) if unclip else 0.0)
        fv = n12 * fn
        accumulate(fx, id1, -fv)
        accumulate(fx, id2, fv)
        # Coulomb cap with the cohesion inside the normal force (LIGGGHTS tangential_reduce)
        batch = ContactBatch(
            interactions=inters,
            id1=id1,
            id2=id2,
            normal=n12,
            arm1=arm1,
            arm2=arm2,
            shear=np.asarray(shear).reshape(m, 3).T,
            sphere_pair=ss,
            cap=reduced_cap(mu, fhm, fcoh, unclip=unclip),
        )
        cb.slide(batch, x, fx, tq)
        return True


def make_cap(cb: CapHost) -> FrictionCap:
    """The strategy of the callback's model: bulk (YADE's cap), tan or correct."""
    model: ContactModel = cb.model
    if not model.caps_in_callback:
        return YadeCap(cb)
    if model.caps_walls_in_callback:
        if model.secant_shear:
            raise ValueError("secant_shear does not combine with capping walls in the callback")
        return CorrectCap(cb)
    return TanCap(cb)
