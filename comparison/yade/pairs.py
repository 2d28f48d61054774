"""The Verlet list of candidate sphere pairs and their cohesion (and unclipping) forces.

:class:`VerletPairs` keeps every pair closer than r_i + r_j + skin with its
constants and rebuilds when a sphere may have moved half the skin; a step
evaluates the geometry, the cohesion force and, where needed, the Hertz + damping
force of every pair once, in numpy (:class:`PairStep`). No YADE: unit-tested
without it (``tests/test_yade_parts.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from comparison import laws
from comparison.yade.bodies import Bodies, accumulate


@dataclass(frozen=True, eq=False)
class PairStep:
    """Per Verlet pair, one step: the geometry and the forces (positive repulsive)."""

    delta: np.ndarray  #: overlap r_i + r_j − |x_i − x_j|
    dv: np.ndarray  #: (3, m) x_i − x_j, from j to i
    dist: np.ndarray  #: |x_i − x_j|
    fcoh: np.ndarray | None  #: cohesion force (only with ``hertz``)
    fhm: np.ndarray | None  #: unclipped Hertz + damping force (with ``hertz`` or ``unclip``)
    touching: int  #: pairs with a positive overlap


class VerletPairs:
    """Candidate sphere pairs (i < j, sorted) closer than r_i + r_j + ``skin``.

    ``hertz``: also keep each pair's Y*, R*, m* (for :meth:`step` with the Hertz
    force). ``on_rebuild(pi, pj)`` is called with each new list, before it replaces
    the old one (the contact cache carries its entries over).
    """

    def __init__(
        self,
        bodies: Bodies,
        skin: float,
        *,
        law: str,
        k: float,
        hertz: bool,
        on_rebuild: Callable[[np.ndarray, np.ndarray], None] | None = None,
    ) -> None:
        if not skin > 0.0:
            raise ValueError(f"skin must be > 0 (got {skin!r})")
        self.bodies = bodies
        self.n = bodies.n
        self.skin = float(skin)
        self.law = law
        self.k = k
        self.hertz = hertz
        self.on_rebuild = on_rebuild
        self.half_skin_component = 0.5 * self.skin / math.sqrt(3.0)
        self.ref: np.ndarray | None = None
        self.rebuilds = 0
        self.pi = self.pj = np.zeros(0, dtype=np.int64)

    def update(self, x: np.ndarray) -> None:
        """Rebuild if a sphere may have moved half the skin since the last rebuild.

        |displacement| <= sqrt(3) max |component|: rebuild before any sphere has
        moved half the skin, so no pair closer than r_i + r_j can be missing.
        """
        ref = self.ref
        if ref is None or float(np.abs(x - ref).max()) > self.half_skin_component:
            self.rebuild(x)

    def rebuild(self, x: np.ndarray) -> None:
        """Candidate pairs closer than r_i + r_j + skin, their constants; reference positions."""
        r = self.bodies.radius
        cutoff = 2.0 * float(r.max()) + self.skin
        pts = np.ascontiguousarray(x.T)
        try:
            from scipy.spatial import cKDTree
        except ImportError:  # numpy only: blocks of an all-pairs distance matrix
            pairs = pairs_bruteforce(pts, cutoff)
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
        self.pi, self.pj = pi, pj
        n = self.n
        self.flat_i = np.concatenate((pi, pi + n, pi + 2 * n))
        self.flat_j = np.concatenate((pj, pj + n, pj + 2 * n))
        self.r1, self.r2 = r[pi], r[pj]
        self.rsum = self.r1 + self.r2
        self.slope = self._area_slope()
        if self.hertz:
            self.ystar, self.rstar, self.mstar = self.bodies.pair_terms(pi, pj)
        self.ids2 = np.concatenate((pi, pj))
        self.incidence = None
        try:
            from scipy import sparse
        except ImportError:
            pass
        else:
            p = np.arange(pi.size)
            self.incidence = sparse.csr_matrix(
                (
                    np.concatenate((np.ones(pi.size), -np.ones(pi.size))),
                    (self.ids2, np.concatenate((p, p))),
                ),
                shape=(n, pi.size),
            )
        if self.on_rebuild is not None:
            self.on_rebuild(pi, pj)
        self.ref = x.copy()
        self.rebuilds += 1

    def _area_slope(self) -> np.ndarray | None:
        """k dA/dδ per pair if the law's area is linear in the overlap, else None.

        Evaluates :func:`comparison.laws.cohesion_area` itself (at δ = 1 and
        checks it at two small overlaps), so the formula stays in one place.
        """
        if self.k <= 0.0 or self.pi.size == 0:
            return None
        r1, r2 = self.r1, self.r2
        slope = np.asarray(laws.cohesion_area(self.law, 1.0, r1, r2), dtype=float)
        for frac in (1e-6, 1e-2):
            delta = frac * (r1 + r2)
            area = np.asarray(laws.cohesion_area(self.law, delta, r1, r2), dtype=float)
            if not np.allclose(area, slope * delta, rtol=1e-12, atol=0.0):
                return None
        return self.k * slope

    def separation(self, x: np.ndarray) -> np.ndarray:
        """(3, m) x_i − x_j of every pair (the list brought up to date first)."""
        self.update(x)
        npairs = self.pi.size
        return (x.ravel()[self.flat_i] - x.ravel()[self.flat_j]).reshape(3, npairs)

    def overlaps(self, x: np.ndarray) -> np.ndarray:
        """Overlap r_i + r_j − |x_i − x_j| of every pair."""
        dv = self.separation(x)
        return self.rsum - np.sqrt(np.einsum("ij,ij->j", dv, dv))

    def step(
        self,
        x: np.ndarray,
        v: np.ndarray | None,
        fx: np.ndarray,
        *,
        unclip: bool,
        hertz: bool = False,
    ) -> PairStep | None:
        """Cohesion (and with ``unclip`` the clipped Hertz part) of every pair, added to ``fx``.

        ``v`` (3, n) are the velocities v(n − 1/2) (needed with ``unclip`` or
        ``hertz``). With ``hertz`` the step also returns F_coh and the unclipped
        F_HM (the friction cap needs them). None when the list is empty.
        """
        dv = self.separation(x)  # from j to i
        npairs = self.pi.size
        if npairs == 0:
            return None
        dist = np.sqrt(np.einsum("ij,ij->j", dv, dv))
        delta = self.rsum - dist
        if self.k > 0.0:  # normal force on i, positive repulsive
            if self.slope is not None:  # k A = k (dA/dδ) δ for the overlap-linear laws
                fn = np.maximum(delta, 0.0) * -self.slope
            else:
                fn = -np.asarray(laws.cohesion_force(self.law, self.k, delta, self.r1, self.r2))
        else:
            fn = np.zeros(npairs)
        fcoh = -fn if hertz else None
        fhm = None
        if unclip or hertz:
            assert v is not None
            w = (v.ravel()[self.flat_i] - v.ravel()[self.flat_j]).reshape(3, npairs)
            approach = -np.einsum("ij,ij->j", w, dv) / dist
            fhm = self.bodies.hertz(delta, approach, self.ystar, self.rstar, self.mstar)
            if unclip:
                fn = fn + np.minimum(fhm, 0.0)
        touching = int(np.count_nonzero(delta > 0.0))
        fv = dv * (fn / dist)
        n = self.n
        if self.incidence is not None:
            fx[:n] += self.incidence @ fv.T
        else:
            accumulate(fx[:n], self.ids2, np.concatenate((fv, -fv), axis=1))
        return PairStep(delta, dv, dist, fcoh, fhm, touching)


def pairs_bruteforce(pts: np.ndarray, cutoff: float, block: int = 256) -> np.ndarray:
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
