"""Initial packing: non-overlapping particle positions inside the cylindrical factory.

Neither simulator creates particles: both read these positions, so both start
from the same state. The algorithm is a deposition-biased random sequential
deposition: particles are placed largest first (in a seeded random order
within each size class, so materials mix); for each, a batch of random points
is drawn uniformly over the factory's cross-section, the sphere is dropped
straight down at each point until it rests on the floor or on a placed sphere,
and the lowest resting place is kept. The bed grows from the bottom like a
poured one (no rolling), far denser than plain random sequential addition,
which jams near 38 % of the available volume and cannot hold the study's beds
in a 22 mm factory. The same seed gives the same positions, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class PackingError(ValueError):
    """The particles do not fit into the factory."""


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder: axis through (0, 0), from ``bottom`` to ``top``."""

    radius: float
    bottom: float
    top: float

    @property
    def volume(self) -> float:
        """Volume [m³]."""
        return math.pi * self.radius**2 * (self.top - self.bottom)


def placement_order(radius: np.ndarray, seed: int) -> np.ndarray:
    """Largest first; a seeded random order among equal radii."""
    rng = np.random.default_rng([seed, 1])
    key = rng.permutation(radius.size)
    return np.lexsort((key, -radius))


def pack_cylinder(
    radius: np.ndarray,
    cylinder: Cylinder,
    seed: int,
    *,
    clearance: float = 0.0,
    candidates: int = 32,
    max_rounds: int = 100,
) -> np.ndarray:
    """Non-overlapping centres (N×3) for spheres of ``radius`` inside ``cylinder``.

    Every pair keeps at least ``clearance`` between surfaces, and every sphere
    keeps ``clearance`` from the cylinder's wall, bottom and top. Raises
    :class:`PackingError` naming how many particles fitted when they do not.
    """
    radius = np.asarray(radius, dtype=float)
    n = radius.size
    rng = np.random.default_rng([seed, 2])
    pos = np.full((n, 3), np.nan)
    placed = np.empty((n, 3))
    placed_r = np.empty(n)
    k = 0
    for idx in placement_order(radius, seed):
        r = radius[idx]
        rho_max = cylinder.radius - r - clearance
        z_lo = cylinder.bottom + r + clearance
        z_hi = cylinder.top - r - clearance
        if rho_max < 0 or z_hi < z_lo:
            raise PackingError(f"a sphere of radius {r:g} m does not fit into the factory")
        for _ in range(max_rounds):
            xy = _disc_points(rng, candidates, rho_max)
            z = _drop_heights(xy, r, clearance, placed[:k], placed_r[:k], z_lo)
            best = int(np.argmin(z))
            if z[best] <= z_hi:
                pos[idx] = placed[k] = (xy[best, 0], xy[best, 1], z[best])
                placed_r[k] = r
                k += 1
                break
        else:
            raise PackingError(
                f"only {k} of {n} particles fit into the factory (radius "
                f"{cylinder.radius:g} m, height {cylinder.top - cylinder.bottom:g} m)"
            )
    return pos


def _disc_points(rng: np.random.Generator, count: int, rho_max: float) -> np.ndarray:
    """``count`` points uniform in a disc of radius ``rho_max`` (K×2)."""
    u = rng.random((count, 2))
    rho = rho_max * np.sqrt(u[:, 0])
    phi = 2.0 * math.pi * u[:, 1]
    return np.column_stack((rho * np.cos(phi), rho * np.sin(phi)))


def _drop_heights(
    xy: np.ndarray, r: float, clearance: float, placed: np.ndarray, placed_r: np.ndarray,
    z_floor: float,
) -> np.ndarray:
    """Height at which a sphere dropped straight down at each ``xy`` comes to rest.

    It stops on the floor or on the highest placed sphere in its path, keeping
    ``clearance`` (plus a relative 1e-9 margin against rounding) between surfaces.
    """
    if placed.shape[0] == 0:
        return np.full(xy.shape[0], z_floor)
    reach = (placed_r + r + clearance) * (1.0 + 1e-9)
    dx = xy[:, None, 0] - placed[None, :, 0]
    dy = xy[:, None, 1] - placed[None, :, 1]
    h2 = reach[None, :] ** 2 - dx * dx - dy * dy
    contact = np.where(h2 > 0.0, placed[None, :, 2] + np.sqrt(np.maximum(h2, 0.0)), -np.inf)
    return np.maximum(z_floor, contact.max(axis=1))


def min_gap(pos: np.ndarray, radius: np.ndarray) -> float:
    """Smallest surface-to-surface distance between any two spheres [m]."""
    diff = pos[:, None, :] - pos[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    gap = dist - radius[:, None] - radius[None, :]
    np.fill_diagonal(gap, np.inf)
    return float(gap.min())


def solid_fraction(radius: np.ndarray, cylinder: Cylinder) -> float:
    """Particle volume over the factory volume."""
    return float((4.0 / 3.0 * math.pi * np.asarray(radius) ** 3).sum() / cylinder.volume)
