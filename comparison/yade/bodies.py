"""The constants of the callback's bodies (spheres and facets) and the contact terms of pairs.

Per-sphere radius, elastic constants and mass, the facets' elastic constants and
velocity groups, read once from the scene (:meth:`Bodies.from_scene`) or given as
arrays (:meth:`Bodies.build`, for tests), and the Hertz constants of a sphere–sphere
contact. numpy and :mod:`comparison.laws` only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from comparison import laws

#: ``refR1 / r`` of YADE's ``Ig2_Facet_Sphere_ScGeom(hertzian=True)`` (measured): a facet
#: contact has R* = r·1e8 r/(r + 1e8 r) = r (1 − 1e-8).
FACET_REF_RADIUS_FACTOR = 1.0e8


@dataclass(frozen=True, eq=False)
class Bodies:
    """Spheres ``0 .. n-1`` and the wall facets after them (arrays indexed by body id)."""

    radius: np.ndarray  #: (n,)
    young: np.ndarray  #: (n,)
    poisson: np.ndarray  #: (n,)
    mass: np.ndarray  #: (n,)
    restitution: float
    facet_ids: tuple[int, ...]
    facet_set: frozenset[int]
    size: int  #: number of body ids covered: spheres and facets
    vel_key: np.ndarray  #: (size,) velocity key of each facet: its rigid group or itself
    young_by_id: np.ndarray  #: (size,) spheres and facets
    poisson_by_id: np.ndarray  #: (size,)

    @property
    def n(self) -> int:
        """Number of spheres."""
        return int(self.radius.size)

    @classmethod
    def build(
        cls,
        radius: Sequence[float] | np.ndarray,
        young: Sequence[float] | np.ndarray,
        poisson: Sequence[float] | np.ndarray,
        mass: Sequence[float] | np.ndarray,
        restitution: float,
        *,
        facets: Mapping[int, tuple[float, float]] | None = None,
        rigid_groups: Sequence[Sequence[int]] = (),
    ) -> Bodies:
        """From arrays; ``facets`` maps each facet id to its (young, poisson)."""
        r = np.asarray(radius, dtype=float)
        n = int(r.size)
        if n == 0:
            raise ValueError("no spheres")
        facets = dict(facets or {})
        facet_ids = tuple(int(f) for f in facets)
        if any(f < n for f in facet_ids):
            raise ValueError("facet ids must come after the sphere ids")
        facet_set = frozenset(facet_ids)
        size = max([n, *(f + 1 for f in facet_ids)])
        vel_key = np.arange(size)
        groups = [list(map(int, g)) for g in rigid_groups if len(g)]
        for k, group in enumerate(groups):
            if not set(group) <= facet_set:
                raise ValueError("rigid_groups must contain facet ids only")
            vel_key[group] = size + k
        young_a = np.asarray(young, dtype=float)
        poisson_a = np.asarray(poisson, dtype=float)
        young_by_id = np.zeros(size)
        poisson_by_id = np.zeros(size)
        young_by_id[:n], poisson_by_id[:n] = young_a, poisson_a
        for f, (y, p) in facets.items():
            young_by_id[f], poisson_by_id[f] = y, p
        return cls(
            radius=r,
            young=young_a,
            poisson=poisson_a,
            mass=np.asarray(mass, dtype=float),
            restitution=float(restitution),
            facet_ids=facet_ids,
            facet_set=facet_set,
            size=size,
            vel_key=vel_key,
            young_by_id=young_by_id,
            poisson_by_id=poisson_by_id,
        )

    @classmethod
    def from_scene(
        cls,
        omega: Any,
        radii: Sequence[float],
        restitution: float,
        *,
        facet_ids: Sequence[int] = (),
        rigid_groups: Sequence[Sequence[int]] = (),
        ids: Sequence[int] | None = None,
    ) -> Bodies:
        """Read the spheres (bodies ``ids``, default ``0 .. len(radii)-1``; ``radii[k]`` is
        body ``ids[k]``'s) and the facets from YADE's ``O``."""
        radius = np.asarray(radii, dtype=float)
        n = int(radius.size)
        if n == 0:
            raise ValueError("no spheres")
        body_ids = list(range(n)) if ids is None else [int(i) for i in ids]
        if len(body_ids) != n:
            raise ValueError(f"{len(body_ids)} sphere ids for {n} radii")
        young, poisson, mass = [], [], []
        for k, i in enumerate(body_ids):
            b = omega.bodies[i]
            if b is None or b.shape.__class__.__name__ != "Sphere":
                raise ValueError(f"body {i} is not a sphere: the spheres must be bodies 0..{n - 1}")
            if not math.isclose(b.shape.radius, radius[k], rel_tol=1e-12):
                raise ValueError(
                    f"radii[{k}] = {radius[k]!r} but body {i} has radius {b.shape.radius!r}"
                )
            young.append(b.material.young)
            poisson.append(b.material.poisson)
            mass.append(b.state.mass)
        fids = [int(f) for f in facet_ids]
        if any(f < n for f in fids):
            raise ValueError("facet ids must come after the sphere ids")
        facets = {}
        for f in fids:
            mat = omega.bodies[f].material
            facets[f] = (mat.young, mat.poisson)
        return cls.build(
            radius, young, poisson, mass, restitution, facets=facets, rigid_groups=rigid_groups
        )

    def pair_terms(self, i: np.ndarray, j: np.ndarray) -> tuple[Any, Any, Any]:
        """Y*, R*, m* of sphere–sphere contacts (i, j)."""
        ystar = laws.effective_young(self.young[i], self.poisson[i], self.young[j], self.poisson[j])
        rstar = laws.equivalent_radius(self.radius[i], self.radius[j])
        mstar = laws.equivalent_mass(self.mass[i], self.mass[j])
        return ystar, rstar, mstar


def accumulate(target: np.ndarray, ids: np.ndarray, values: np.ndarray) -> None:
    """target[ids] += values.T (rows of ``target``, columns of ``values``), summing repeats."""
    size = target.shape[0]
    for c in range(3):
        target[:, c] += np.bincount(ids, weights=values[c], minlength=size)


def mindlin_coefficients(
    y1: np.ndarray, p1: np.ndarray, y2: np.ndarray, p2: np.ndarray, rstar: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(kno, kso) = (4/3 E* sqrt(R*), 8 sqrt(R*) G*) with body 1's material first.

    The arithmetic of ``Ip2_FrictMat_FrictMat_MindlinPhys``: E* = E1 E2 / ((1 − ν1²) E2 +
    (1 − ν2²) E1), G* = 1 / ((2 − ν1)/G1 + (2 − ν2)/G2) with G = E / (2 (1 + ν)).
    """
    g1 = y1 / (2.0 * (1.0 + p1))
    g2 = y2 / (2.0 * (1.0 + p2))
    gstar = 1.0 / ((2.0 - p1) / g1 + (2.0 - p2) / g2)
    ystar = y1 * y2 / ((1.0 - p1 * p1) * y2 + (1.0 - p2 * p2) * y1)
    sr = np.sqrt(rstar)
    return 4.0 / 3.0 * ystar * sr, 8.0 * sr * gstar
