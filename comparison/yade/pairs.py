"""The Verlet list of candidate sphere pairs of the cohesion callback.

:class:`VerletPairs` keeps every pair closer than r_i + r_j + skin and rebuilds when
a sphere may have moved half the skin; the compiled pass
(:mod:`comparison.yade.kernel`) evaluates the pairs each step. :func:`law_constants`
turns a cohesion law into the pass's law code and per-pair constant. No YADE:
unit-tested without it (``tests/test_yade_parts.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from comparison import laws
from comparison.yade import kernel
from comparison.yade.bodies import Bodies


class VerletPairs:
    """Candidate sphere pairs (i < j, sorted) closer than r_i + r_j + ``skin``.

    ``on_rebuild(pi, pj)`` is called with each new list, before it replaces the old
    one (the pair history carries its entries over).
    """

    def __init__(
        self,
        bodies: Bodies,
        skin: float,
        *,
        on_rebuild: Callable[[np.ndarray, np.ndarray], None] | None = None,
    ) -> None:
        if not skin > 0.0:
            raise ValueError(f"skin must be > 0 (got {skin!r})")
        self.bodies = bodies
        self.n = bodies.n
        self.skin = float(skin)
        self.on_rebuild = on_rebuild
        self.half_skin_component = 0.5 * self.skin / math.sqrt(3.0)
        self.ref: np.ndarray | None = None
        self.rebuilds = 0
        self.pi = self.pj = np.zeros(0, dtype=np.int64)

    def update(self, x: np.ndarray) -> None:
        """Rebuild if a sphere may have moved half the skin since the last rebuild.

        ``x`` (n, 3). |displacement| <= sqrt(3) max |component|: rebuild before any
        sphere has moved half the skin, so no pair closer than r_i + r_j can be missing.
        """
        ref = self.ref
        if ref is None or kernel.max_step(x, ref) > self.half_skin_component:
            self.rebuild(x)

    def rebuild(self, x: np.ndarray) -> None:
        """Candidate pairs closer than r_i + r_j + skin; reference positions (``x`` (n, 3))."""
        r = self.bodies.radius
        cutoff = 2.0 * float(r.max()) + self.skin
        pts = np.ascontiguousarray(x)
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
        pi, pj = np.ascontiguousarray(pi), np.ascontiguousarray(pj)
        if self.on_rebuild is not None:
            self.on_rebuild(pi, pj)
        self.pi, self.pj = pi, pj
        self.ref = pts.copy()
        self.rebuilds += 1


def law_constants(law: str, k: float, r1: np.ndarray, r2: np.ndarray) -> tuple[int, np.ndarray]:
    """The compiled pass's law code and per-pair constant for ``law`` with density ``k``.

    Overlap-linear areas give k dA/dδ (:data:`~comparison.yade.kernel.LAW_LINEAR`),
    SJKR's intersection disc k (:data:`~comparison.yade.kernel.LAW_DISC`). Which one
    is asked of :func:`comparison.laws.cohesion_area` itself (at δ = 1, checked at two
    small overlaps), so the formula stays in one place.
    """
    if k <= 0.0 or law == "none" or r1.size == 0:
        return kernel.LAW_NONE, np.zeros(r1.size)
    slope = np.asarray(laws.cohesion_area(law, 1.0, r1, r2), dtype=float)
    for frac in (1e-6, 1e-2):
        delta = frac * (r1 + r2)
        area = np.asarray(laws.cohesion_area(law, delta, r1, r2), dtype=float)
        if not np.allclose(area, slope * delta, rtol=1e-12, atol=0.0):
            break
    else:
        return kernel.LAW_LINEAR, k * slope
    if law != "sjkr":
        raise ValueError(f"law {law!r}: its area is neither linear in the overlap nor SJKR's disc")
    return kernel.LAW_DISC, np.full(r1.size, float(k))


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
