"""The contacts the callback caps in one step (:class:`ContactBatch`) and the sliding correction.

A batch holds YADE's interactions (columns) with the arrays of the step: ids,
ScGeom normal, levers, elastic shear force and the cap. :func:`slide` rescales the
contacts above their cap to it and corrects the force and torque YADE applied.
The interactions only need ``phys.shearForce``/``shearElastic``/``isSliding``
and, for wall rows, ``geom.contactPoint``: tests pass stand-ins.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comparison.yade.bodies import accumulate


@dataclass(eq=False)
class ContactBatch:
    """Interactions to cap, one column each (``(3, m)`` vectors, ``(m,)`` scalars)."""

    interactions: list[Any]
    id1: np.ndarray
    id2: np.ndarray
    normal: np.ndarray  #: ScGeom normal, from id1 to id2
    arm1: np.ndarray  #: lever r1 − δ/2 (sphere–sphere columns)
    arm2: np.ndarray  #: lever r2 − δ/2
    shear: np.ndarray  #: ``shearElastic`` after the InteractionLoop
    sphere_pair: np.ndarray  #: bool: sphere–sphere (else sphere–facet)
    cap: np.ndarray  #: friction cap of each contact
    shear_norm: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        se = self.shear
        self.shear_norm = np.sqrt(np.einsum("ij,ij->j", se, se))

    def sliding(self) -> np.ndarray:
        """Columns whose elastic shear force exceeds the cap."""
        return np.flatnonzero(self.shear_norm > self.cap)


def slide(
    batch: ContactBatch,
    rows: np.ndarray,
    x: np.ndarray,
    fx: np.ndarray,
    tq: np.ndarray,
    n: int,
    split: dict[str, float],
) -> None:
    """Rescale the shear force of columns ``rows`` to the cap; correct force and torque.

    Writes ``shearElastic`` (the history YADE rotates and increments next step),
    ``shearForce`` and ``isSliding``, and adds to ``fx`` and ``tq`` the difference
    to the shear force YADE applied (at the contact point, as
    ``applyForceAtContactPoint``). ``x`` (3, n) are the sphere centres, ``n`` the
    number of spheres; ``split["contacts"]`` gets the seconds of the writes.
    """
    new = batch.shear[:, rows] * (batch.cap[rows] / batch.shear_norm[rows])
    old = np.empty((3, rows.size))  # the shear force YADE applied (elastic + damping)
    inters = batch.interactions
    t0 = time.perf_counter()
    for k, (r, vec) in enumerate(zip(rows.tolist(), new.T.tolist(), strict=True)):
        p = inters[r].phys
        f = p.shearForce
        old[0, k], old[1, k], old[2, k] = f[0], f[1], f[2]
        p.shearElastic = vec
        p.shearForce = vec
        p.isSliding = True
    split["contacts"] += time.perf_counter() - t0
    # YADE applied -shearForce on id1 and +shearForce on id2, at the contact point
    d1 = old - new  # correction of the force on id1
    a, b = batch.id1[rows], batch.id2[rows]
    accumulate(fx, a, d1)
    accumulate(fx, b, -d1)
    ssr = batch.sphere_pair[rows]
    if np.any(ssr):
        k = rows[ssr]
        t = np.cross(batch.normal[:, k].T, d1[:, ssr].T).T
        accumulate(tq, a[ssr], t * batch.arm1[k])
        accumulate(tq, b[ssr], t * batch.arm2[k])
    for k in np.flatnonzero(~ssr).tolist():
        # a wall contact: torque on the sphere about its centre (facets are fixed)
        cp = inters[rows[k]].geom.contactPoint
        cpv = np.array([cp[0], cp[1], cp[2]])
        if a[k] < n:  # the sphere is id1: +(cp - x1) x d1
            t = np.cross(cpv - x[:, a[k]], d1[:, k])
            accumulate(tq, a[k : k + 1], t[:, None])
        else:  # the sphere is id2: -(cp - x2) x d1
            t = -np.cross(cpv - x[:, b[k]], d1[:, k])
            accumulate(tq, b[k : k + 1], t[:, None])
