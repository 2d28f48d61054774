"""Cohesion and unclipping on YADE's own sphere–facet interactions (``--surfaces stl``).

Computed per real sphere–facet interaction from YADE's ``ScGeom`` (overlap
``penetrationDepth``, ``normal``), so a sphere touching two facets gets two
cohesion forces exactly as it gets two Hertz forces. ``omega`` is YADE's ``O``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from comparison import laws
from comparison.yade.bodies import Bodies, accumulate

#: Up to this many facets the wall contacts are found facet by facet (``withBody``),
#: above it by one pass over all real interactions.
WITH_BODY_MAX_FACETS = 16


class FacetContacts:
    """The sphere–facet interactions of a step, their cohesion and Hertz forces."""

    def __init__(self, omega: Any, bodies: Bodies, *, law: str, k_wall: float) -> None:
        self.omega = omega
        self.bodies = bodies
        self.law = law
        self.k_wall = k_wall
        self._live_seen = -2
        self._facets_live: list[int] = []

    def interactions(self, live: int) -> list[Any]:
        """Every real sphere–facet interaction.

        ``live`` is the number of bodies that exist (it drops when a facet is erased).
        """
        omega = self.omega
        if live != self._live_seen:  # a body was erased (or added): check the facets
            self._facets_live = [f for f in self.bodies.facet_ids if omega.bodies[f] is not None]
            self._live_seen = live
        if len(self._facets_live) <= WITH_BODY_MAX_FACETS:
            # per facet: withBody walks the facet's potential interactions too (tall
            # facets have many), and crashes YADE on an erased id
            inters = [i for f in self._facets_live for i in omega.interactions.withBody(f)]
            return [i for i in inters if i.isReal]
        n, facets = self.bodies.n, self.bodies.facet_set
        return [  # many facets: one pass over the real interactions is cheaper
            i
            for i in omega.interactions
            if (i.id1 >= n or i.id2 >= n) and (i.id1 in facets or i.id2 in facets)
        ]

    def geometry(self, live: int) -> tuple[list[int], list[float]]:
        """(id1, id2) and (overlap, normal) of every real sphere–facet interaction."""
        ids: list[int] = []
        geo: list[float] = []
        add_ids, add_geo = ids.extend, geo.extend
        for inter in self.interactions(live):
            g = inter.geom
            nv = g.normal
            add_ids((inter.id1, inter.id2))
            add_geo((g.penetrationDepth, nv[0], nv[1], nv[2]))
        return ids, geo

    def velocities(self, fids: np.ndarray) -> np.ndarray:
        """Velocities (3, m) of the facets ``fids`` (one read per facet or rigid group)."""
        omega = self.omega
        keys = self.bodies.vel_key[fids]
        uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        vel = np.empty((3, uniq.size))
        for k, f in enumerate(fids[first].tolist()):  # a facet in contact: it exists
            s = omega.bodies[f].state.vel
            vel[0, k], vel[1, k], vel[2, k] = s[0], s[1], s[2]
        return vel[:, inverse]

    def cohesion(self, delta: np.ndarray, id1: np.ndarray, id2: np.ndarray) -> np.ndarray:
        """Cohesion force of sphere–facet rows (0 without wall cohesion)."""
        if self.k_wall <= 0.0:
            return np.zeros(delta.size)
        sph = np.where(id1 < self.bodies.n, id1, id2)
        r = self.bodies.radius[sph]
        return np.asarray(laws.cohesion_force(self.law, self.k_wall, delta, r))

    def hertz(
        self, delta: np.ndarray, n12: np.ndarray, id1: np.ndarray, id2: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """Unclipped Hertz + damping force of sphere–facet rows, with YADE's facet R*."""
        sphere_is_1 = id1 < self.bodies.n
        sph = np.where(sphere_is_1, id1, id2)
        fac = np.where(sphere_is_1, id2, id1)
        vf = self.velocities(fac)
        w = np.where(sphere_is_1, v[:, sph] - vf, vf - v[:, sph])  # v(id1) - v(id2)
        approach = np.einsum("ij,ij->j", w, n12)
        return self.bodies.hertz(delta, approach, *self.bodies.facet_terms(sph, fac))

    def forces(self, v: np.ndarray | None, fx: np.ndarray, live: int, *, unclip: bool) -> bool:
        """Cohesion (and with ``unclip`` the clipped Hertz part) of every facet contact.

        Added to ``fx`` (one row per body id); returns whether any facet got a force.
        """
        ids, geo = self.geometry(live)
        if not ids:
            return False
        ab = np.asarray(ids, dtype=np.int64).reshape(-1, 2)
        id1, id2 = ab[:, 0], ab[:, 1]
        gm = np.asarray(geo).reshape(-1, 4).T
        fn = -self.cohesion(gm[0], id1, id2)  # positive repulsive
        if unclip:
            assert v is not None
            fn += np.minimum(self.hertz(gm[0], gm[1:], id1, id2, v), 0.0)
        # ScGeom's normal points from id1 to id2; a repulsive fn pushes id1 along -normal
        fv = gm[1:] * fn
        accumulate(fx, id1, -fv)
        accumulate(fx, id2, fv)
        return True
