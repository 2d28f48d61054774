"""YADE's ``MindlinPhys`` of each Verlet pair, cached across steps, and the secant shear rule.

Before the InteractionLoop a pair whose overlap was positive at the previous
step has a real interaction; :class:`PhysCache` keeps its phys until the pair
separates, so that writing a contact costs one attribute write and no lookup
(``docs/yade-cohesion.md``). ``omega`` is YADE's ``O`` (only ``iter`` and
``interactions`` are used: tests pass a stand-in).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

#: Overlaps within this fraction of r_i + r_j of 0 are read from YADE, not inferred
#: from the callback's own overlaps (which agree with YADE's to rounding).
EDGE_OVERLAP = 1.0e-9


class PhysCache:
    """Per Verlet pair: its live ``MindlinPhys`` (or None) and the overlap of the last call.

    ``split["contacts"]`` accumulates the seconds spent on single interactions.
    """

    def __init__(self, omega: Any, n: int, split: dict[str, float]) -> None:
        self.omega = omega
        self.n = n
        self.split = split
        self.phys = np.zeros(0, dtype=object)
        self.ok = np.zeros(0, dtype=bool)  #: whether ``phys`` holds the live one
        self.delta_prev: np.ndarray | None = None
        #: the overlap each live contact had at the previous step (see :meth:`live`)
        self.delta_last = np.zeros(0)
        self.iter = -2
        self.key: np.ndarray | None = None

    def live(self, delta: np.ndarray, pi: np.ndarray, pj: np.ndarray, rsum: np.ndarray) -> Any:
        """Rows whose YADE interaction exists now (before the loop), phys cached.

        A pair whose overlap at the previous step (the same positions YADE's loop
        used then) was positive has a real interaction now, created at the latest
        in that step's loop; its ``MindlinPhys`` is cached until the pair
        separates (YADE then erases the interaction and a new contact gets a new
        phys). Overlaps within :data:`EDGE_OVERLAP` of 0, and every contact on
        the first call or after a gap in the steps, are looked up in YADE
        instead. Rows touching now but not returned are contacts that start in
        this step.
        """
        omega = self.omega
        it = omega.iter
        cache, ok = self.phys, self.ok
        prev = self.delta_prev
        touching = delta > 0.0
        if prev is None or it != self.iter + 1:
            prev = np.zeros(delta.size)
            check = np.flatnonzero(touching)  # unknown history: ask YADE
        else:
            edge = np.abs(prev) <= EDGE_OVERLAP * rsum
            check = np.flatnonzero(touching & (edge | ((prev > 0.0) & ~ok)))
        live = touching & (prev > 0.0)
        ok &= live  # a pair that is not in contact (or only starts now) has no valid phys
        if check.size:
            t0 = time.perf_counter()
            interactions = omega.interactions
            for r, i, j in zip(check.tolist(), pi[check].tolist(), pj[check].tolist(),
                               strict=True):  # fmt: skip
                inter = interactions[i, j] if interactions.has(i, j) else None
                if inter is None or not inter.isReal:
                    ok[r] = live[r] = False
                    continue
                cache[r] = inter.phys
                prev[r] = inter.geom.penetrationDepth
                ok[r] = live[r] = prev[r] > 0.0
            self.split["contacts"] += time.perf_counter() - t0
        self.delta_prev = delta
        self.delta_last = prev
        self.iter = it
        return np.flatnonzero(live)

    def store(self, row: int, phys: Any) -> None:
        """Cache the phys of a contact that started in this step (found after the loop)."""
        self.phys[row] = phys
        self.ok[row] = True

    def write(self, live: np.ndarray, delta: np.ndarray, tan: list[float] | None, *,
              secant: bool) -> None:  # fmt: skip
        """Write the live contacts: the secant shear rescaling and/or tan(phi), in one pass.

        With ``secant`` each contact's elastic shear force (that of the previous
        step, at the stiffness of the overlap then, :attr:`delta_last`) is scaled
        by k_s(δ)/k_s(δ_prev) = sqrt(δ/δ_prev), which makes YADE's history
        LIGGGHTS's (stored displacement × current stiffness). ``tan`` (one per
        live row) becomes each contact's ``tangensOfFrictionAngle``.
        """
        if live.size == 0 or (tan is None and not secant):
            return
        phys = self.phys[live].tolist()
        if secant:
            factor = np.sqrt(delta[live] / self.delta_last[live]).tolist()
        t0 = time.perf_counter()
        if secant and tan is not None:
            for p, t, f in zip(phys, tan, factor, strict=True):
                p.shearElastic = p.shearElastic * f
                p.tangensOfFrictionAngle = t
        elif secant:
            for p, f in zip(phys, factor, strict=True):
                p.shearElastic = p.shearElastic * f
        else:
            assert tan is not None
            for p, t in zip(phys, tan, strict=True):
                p.tangensOfFrictionAngle = t
        self.split["contacts"] += time.perf_counter() - t0

    def remap(self, pi: np.ndarray, pj: np.ndarray) -> None:
        """Carry the cached phys and previous overlaps over to a rebuilt Verlet list.

        A pair new to the list was farther than r_i + r_j at the last step (the
        skin guarantees it), so it starts with no contact.
        """
        key = pi * self.n + pj  # sorted: the list is ordered by (pi, pj)
        phys = np.full(key.size, None, dtype=object)
        ok = np.zeros(key.size, dtype=bool)
        prev = np.full(key.size, -1.0)
        old_key = self.key
        if old_key is not None and old_key.size and self.delta_prev is not None:
            idx = np.minimum(np.searchsorted(old_key, key), old_key.size - 1)
            same = old_key[idx] == key
            phys[same] = self.phys[idx[same]]
            ok[same] = self.ok[idx[same]]
            prev[same] = self.delta_prev[idx[same]]
        self.key = key
        self.phys, self.ok = phys, ok
        if self.delta_prev is not None:
            self.delta_prev = prev
