"""A heap poured through a funnel onto a round plate: its angle of repose.

:class:`Heap` holds the parameters (SI) of ``examples/heap_funnel.py``: spheres are
inserted in batches above a conical funnel, fall through it onto a plate, and those that
roll off the plate are erased once they fall below it. :func:`repose_angle` measures the
heap's angle from the spheres' positions (pure; tested on hand-built cones). No YADE import.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class Heap:
    """The pour's parameters (SI units)."""

    law: str = "sjkr"
    cohesion_energy_density: float = 2.0e4  #: k [J/m^3]
    friction: float = 0.5
    restitution: float = 0.3
    radius: float = 1.0e-3
    young: float = 1.0e7
    poisson: float = 0.3
    density: float = 2500.0
    plate_radius: float = 0.015  #: the plate the heap stands on [m]
    funnel_top_radius: float = 0.01
    funnel_outlet_radius: float = 0.0035
    funnel_height: float = 0.01  #: from the outlet up [m]
    outlet_height: float = 0.012  #: the funnel outlet above the plate [m]
    batch: int = 4  #: spheres inserted at a time ...
    insert_every: int = 500  #: ... every so many steps
    batches: int = 90
    settle_steps: int = 30000  #: after the last batch
    erase_below: float = -0.01  #: spheres below this height are erased [m]
    dt: float = 1.0e-5
    seed: int = 1

    def tiny(self) -> Heap:
        """The CI version: 60 spheres on a small plate, 17 500 steps."""
        return replace(self, plate_radius=0.008, batches=15, settle_steps=10000)

    @property
    def steps(self) -> int:
        return self.batches * self.insert_every + self.settle_steps

    def floor_positions(self) -> np.ndarray:
        """(m, 2): the rough floor's fixed spheres (radius :attr:`radius`, resting on the
        plate), a triangular lattice of touching spheres within the plate."""
        d = 2.0 * self.radius
        m = int(self.plate_radius / d) + 1
        pts = [((i + 0.5 * (j % 2)) * d, j * d * math.sqrt(3.0) / 2.0)
               for j in range(-m - 1, m + 2) for i in range(-m - 1, m + 2)]  # fmt: skip
        xy = np.array(pts)
        return xy[np.hypot(xy[:, 0], xy[:, 1]) <= self.plate_radius - self.radius]

    def batch_positions(self, k: int) -> np.ndarray:
        """(batch, 3): where batch ``k``'s spheres appear, above the funnel's mouth."""
        rng = np.random.default_rng([self.seed, k])
        z = self.outlet_height + self.funnel_height + 3.0 * self.radius
        ring = 0.5 * (self.funnel_top_radius - 2.0 * self.radius)
        phi = 2.0 * math.pi * (np.arange(self.batch) + rng.uniform(0.0, 1.0)) / self.batch
        rho = ring * rng.uniform(0.6, 1.0, self.batch)
        return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), np.full(self.batch, z)])

    def batch_radii(self, k: int) -> np.ndarray:
        """The radii of batch ``k`` (±10 % about :attr:`radius`)."""
        rng = np.random.default_rng([self.seed, k, 1])
        return self.radius * (1.0 + 0.1 * rng.uniform(-1.0, 1.0, self.batch))


def repose_angle(pos: np.ndarray, radius: np.ndarray, *, plate_radius: float,
                 floor: float = 0.0, below: float = math.inf,
                 bin_width: float | None = None) -> float:  # fmt: skip
    """The heap's angle of repose [degrees] from its spheres' positions.

    The surface height in rings about the vertical axis through the plate centre is the
    highest sphere top in each ring (spheres whose centre is below ``floor`` or above
    ``below``, e.g. still in the funnel, are left out); the angle is
    that of the least-squares line through the rings between 15 % and 85 % of the heap's
    radius (the last ring with a sphere, at most the plate's), where the flanks are.
    Returns nan when fewer than three rings are there.
    """
    pos = np.asarray(pos, dtype=float).reshape(-1, 3)
    r = np.asarray(radius, dtype=float)
    on = (pos[:, 2] > floor) & (pos[:, 2] < below)
    on &= np.hypot(pos[:, 0], pos[:, 1]) <= plate_radius
    if not on.any():
        return math.nan
    pos, r = pos[on], r[on]
    width = float(r.mean()) if bin_width is None else float(bin_width)
    rho = np.hypot(pos[:, 0], pos[:, 1])
    ring = (rho // width).astype(int)
    top = pos[:, 2] + r
    edges = np.unique(ring)
    height = np.array([top[ring == k].max() for k in edges])
    centre = (edges + 0.5) * width
    extent = min(float(rho.max() + r.max()), plate_radius)
    flank = (centre >= 0.15 * extent) & (centre <= 0.85 * extent)
    if flank.sum() < 3:
        return math.nan
    slope = np.polyfit(centre[flank], height[flank], 1)[0]
    return math.degrees(math.atan(max(-slope, 0.0)))


@dataclass(frozen=True)
class Drum:
    """A rotating drum of facets, a third full of spheres (``examples/rotating_drum.py``)."""

    law: str = "sjkr"
    cohesion_energy_density: float = 2.0e4  #: k [J/m^3]
    friction: float = 0.5
    restitution: float = 0.3
    radius: float = 1.0e-3
    young: float = 1.0e7
    poisson: float = 0.3
    density: float = 2500.0
    drum_radius: float = 0.02
    drum_length: float = 0.008  #: along the axis (y) [m]
    fill: float = 0.3  #: the share of the drum's cross-section the spheres fill
    angular_velocity: float = 7.0  #: [rad/s] (Froude number ω² R / g = 0.1)
    settle_steps: int = 10000
    turn_steps: int = 30000  #: rotating (about a third of a turn), then measured
    dt: float = 1.0e-5
    seed: int = 1

    def tiny(self) -> Drum:
        """The CI version: a drum 24 mm across, about 100 spheres, 9 000 steps."""
        return replace(self, drum_radius=0.012, angular_velocity=9.0, settle_steps=3000,
                       turn_steps=6000)  # fmt: skip

    @property
    def steps(self) -> int:
        return self.settle_steps + self.turn_steps

    def particles(self) -> np.ndarray:
        """(n, 4): a loose cubic lattice in the drum's lower part, radii ±10 %."""
        rng = np.random.default_rng(self.seed)
        d = 2.2 * self.radius
        rr = self.drum_radius - 1.2 * self.radius
        xs = np.arange(-rr, rr + 1e-12, d)
        ys = np.arange(-0.5 * self.drum_length + 1.2 * self.radius,
                       0.5 * self.drum_length - 1.2 * self.radius + 1e-12, d)  # fmt: skip
        pts = np.array([(x, y, z) for z in xs for y in ys for x in xs
                        if x * x + z * z <= rr * rr])  # fmt: skip
        # fill from the bottom up to the share of the cross-section asked for
        want = round(self.fill * math.pi * self.drum_radius**2 * self.drum_length / d**3)
        pts = pts[np.argsort(pts[:, 2], kind="stable")][: max(want, 1)]
        r = self.radius * (1.0 + 0.1 * rng.uniform(-1.0, 1.0, len(pts)))
        return np.column_stack([pts, r])


def surface_angle(pos: np.ndarray, radius: np.ndarray, *, drum_radius: float,
                  bin_width: float | None = None) -> float:  # fmt: skip
    """The slope of a drum's free surface [degrees], in the x–z plane across the axis (y).

    The surface height in columns along x is the highest sphere top of each column; the
    angle is that of the least-squares line through the columns in the middle 60 % of the
    bed's width (away from the drum's wall). Returns nan with fewer than three columns.
    """
    pos = np.asarray(pos, dtype=float).reshape(-1, 3)
    r = np.asarray(radius, dtype=float)
    if len(r) == 0:
        return math.nan
    width = 2.0 * float(r.mean()) if bin_width is None else float(bin_width)
    col = np.floor(pos[:, 0] / width).astype(int)
    top = pos[:, 2] + r
    cols = np.unique(col)
    height = np.array([top[col == c].max() for c in cols])
    centre = (cols + 0.5) * width
    lo, hi = float(pos[:, 0].min()), float(pos[:, 0].max())
    mid = 0.5 * (lo + hi)
    keep = np.abs(centre - mid) <= 0.3 * (hi - lo)
    keep &= np.abs(centre) < drum_radius
    if keep.sum() < 3:
        return math.nan
    slope = np.polyfit(centre[keep], height[keep], 1)[0]
    return math.degrees(math.atan(abs(slope)))
