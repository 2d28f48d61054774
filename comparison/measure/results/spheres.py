"""Measures of a particle snapshot, the same for both simulators: contacts, volumes,
porosities, the ejected compact, particles lost.

porosity
    every porosity is a fraction (the report prints percent). 1 − V_solid / V_cavity,
    V_cavity = die polygon area × height; V_solid is the volume of the *union* of
    the spheres inside that cavity (overlaps counted once): the sum of the sphere
    volumes minus every pairwise lens overlap, minus the caps beyond the punch
    faces and beyond the die's side planes (triple overlaps and the wedge beyond
    two side planes at a polygon vertex are neglected; on the demo bed at 8 mm the
    union agrees with a Monte Carlo estimate to 3e-4). ``porosity_initial``: the
    poured bed at the start of compaction, height = top of the bed (highest sphere
    top); ``porosity_final``: at maximum compaction, height = punch gap;
    ``porosity_compact``: the ejected compact at rest (snapshot ``final``), the
    largest cluster of touching spheres in its own envelope, the cylinder
    measured from the particles (``compact_height`` = highest sphere top − lowest
    sphere bottom, ``compact_radius`` = largest distance of a sphere's surface from
    the cluster's axis through its centroid, ``compact_particles``).
    ``porosity_nominal_*``: 1 − Σ sphere volumes / V, overlaps counted as solid
    twice, as a porosity computed from the particles' mass and density is:
    ``_initial`` (die area × bed top), ``_final`` (× punch gap), ``_retraction``
    (× retraction gap), ``_compact`` (the compact's envelope); ``porosity_factory``:
    1 − the factory's solid fraction (the initial packing in its generation region).
contacts
    particle–particle pairs with a positive overlap, counted from the snapshots
    at matrix removal + ``contact_times`` (0.01 s and 0.05 s);
    ``eliminated_contacts_percent`` = 100 (N₁ − N₂)/N₁ (paper §2.3,
    :func:`eliminated_percent`).
particles lost
    particles below the lower punch face minus one diameter, or outside the
    domain (escaped: LIGGGHTS drops them, YADE parks them; neither writes them to
    a snapshot), at the end (:func:`particles_lost`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from comparison.measure import network


def contact_pairs(pos: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i < j) of overlapping spheres and their overlaps."""
    from scipy.spatial import cKDTree

    if len(radius) < 2:
        return np.empty((0, 2), dtype=int), np.empty(0)
    tree = cKDTree(pos)
    pairs = tree.query_pairs(2.0 * float(np.max(radius)), output_type="ndarray")
    if pairs.size == 0:
        return np.empty((0, 2), dtype=int), np.empty(0)
    d = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    overlap = radius[pairs[:, 0]] + radius[pairs[:, 1]] - d
    keep = overlap > 0.0
    return pairs[keep], overlap[keep]


def count_contacts(snapshot: pd.DataFrame) -> int:
    """Particle–particle contacts (positive overlap) in a snapshot."""
    pos = snapshot[["x", "y", "z"]].to_numpy(float)
    pairs, _ = contact_pairs(pos, snapshot["radius"].to_numpy(float))
    return len(pairs)


def lens_volume(d: np.ndarray, r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Volume of the intersection of two spheres at centre distance ``d``."""
    d = np.asarray(d, float)
    r1 = np.asarray(r1, float)
    r2 = np.asarray(r2, float)
    v = (math.pi * (r1 + r2 - d) ** 2
         * (d * d + 2 * d * r2 - 3 * r2 * r2 + 2 * d * r1 + 6 * r1 * r2 - 3 * r1 * r1)
         / (12.0 * d))
    inside = d <= np.abs(r1 - r2)
    v = np.where(inside, 4.0 / 3.0 * math.pi * np.minimum(r1, r2) ** 3, v)
    return np.where(d >= r1 + r2, 0.0, v)


def cap_volume(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Volume of a spherical cap of height ``h`` (0 <= h <= 2r)."""
    h = np.clip(h, 0.0, 2.0 * r)
    return math.pi * h * h * (3.0 * r - h) / 3.0


def die_side_planes(pos: np.ndarray, die_radius: float,
                    n_sides: int) -> tuple[np.ndarray, np.ndarray]:
    """The side plane of the die each sphere centre lies farthest beyond: its outward
    unit normal in the xy plane ``(k, 2)`` and the signed distance of the centre beyond
    it ``(k,)`` (regular ``n_sides``-gon inscribed in ``die_radius``, a vertex at angle 0,
    as :mod:`comparison.inputs.geometry`)."""
    pos = np.asarray(pos, float).reshape(-1, 3)
    angles = math.pi * (2.0 * np.arange(n_sides) + 1.0) / n_sides  # side normals
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    apothem = die_radius * math.cos(math.pi / n_sides)
    beyond = pos[:, :2] @ normals.T - apothem  # signed distance beyond each side
    side = beyond.argmax(axis=1)
    return normals[side], beyond[np.arange(len(pos)), side]


def die_wall_caps(pos: np.ndarray, r: np.ndarray, die_radius: float,
                  n_sides: int) -> np.ndarray:
    """Volume of each sphere beyond the side planes of the die (regular ``n_sides``-gon
    inscribed in ``die_radius``, a vertex at angle 0, as :mod:`comparison.inputs.geometry`).

    Each sphere loses its cap beyond the side plane it crosses most: a sphere at a
    vertex also crosses the neighbouring plane, and summing both caps would count
    nearly the whole cap twice at many sides. What lies beyond the second plane
    only is neglected (none at a side's middle, a sliver near a vertex).
    """
    r = np.asarray(r, float)
    if not len(r):
        return np.zeros(0)
    _, beyond = die_side_planes(pos, die_radius, n_sides)
    return cap_volume(r, r + beyond)


def solid_volume(snapshot: pd.DataFrame, z_bottom: float, z_top: float,
                 die: tuple[float, int] | None = None) -> float:
    """Union volume of the spheres between two planes (pairwise lens correction).

    ``die``: (radius, sides) of the die polygon; the parts of the spheres beyond
    its side planes are not counted either.
    """
    pos = snapshot[["x", "y", "z"]].to_numpy(float)
    r = snapshot["radius"].to_numpy(float)
    inside = (pos[:, 2] + r > z_bottom) & (pos[:, 2] - r < z_top)
    pos, r = pos[inside], r[inside]
    v = 4.0 / 3.0 * math.pi * r**3
    v -= cap_volume(r, z_bottom - (pos[:, 2] - r))
    v -= cap_volume(r, (pos[:, 2] + r) - z_top)
    if die is not None:
        v -= die_wall_caps(pos, r, *die)
    pairs, _ = contact_pairs(pos, r)
    total = float(v.sum())
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.linalg.norm(pos[i] - pos[j], axis=1)
        total -= float(lens_volume(d, r[i], r[j]).sum())
    return total


def porosity(snapshot: pd.DataFrame, area: float, z_bottom: float, z_top: float,
             die: tuple[float, int] | None = None) -> float:
    """1 − V_solid/V_cavity for the cavity of cross-section ``area`` between two planes."""
    return 1.0 - solid_volume(snapshot, z_bottom, z_top, die) / (area * (z_top - z_bottom))


def sphere_volume(snapshot: pd.DataFrame) -> float:
    """Sum of the sphere volumes (overlaps counted twice) [m³]."""
    return float((4.0 / 3.0 * math.pi * snapshot["radius"].to_numpy(float) ** 3).sum())


def nominal_porosity(solid: float, volume: float) -> float:
    """1 − ``solid``/``volume``: a porosity from the particles' summed volume."""
    return 1.0 - solid / volume


def largest_cluster(snapshot: pd.DataFrame) -> pd.DataFrame:
    """The rows of the largest set of spheres connected by contacts (positive overlap)."""
    n = len(snapshot)
    if n < 2:
        return snapshot
    pos = snapshot[["x", "y", "z"]].to_numpy(float)
    pairs, _ = contact_pairs(pos, snapshot["radius"].to_numpy(float))
    label = network.components(n, pairs[:, 0], pairs[:, 1])
    return snapshot[label == np.bincount(label).argmax()]


def fragment_sizes(pos: np.ndarray, radius: np.ndarray) -> list[int]:
    """The sizes of the sets of spheres connected by contacts (positive overlap), largest
    first; a sphere touching none is a fragment of one."""
    pairs, _ = contact_pairs(np.asarray(pos, float), np.asarray(radius, float))
    return network.fragment_sizes(len(radius), pairs[:, 0], pairs[:, 1])


def compact_envelope(snapshot: pd.DataFrame) -> dict[str, Any]:
    """The ejected compact: its envelope measured from the particles and its porosities.

    The compact is :func:`largest_cluster`; its envelope the cylinder about the
    vertical axis through the cluster's centroid, from the lowest sphere bottom to
    the highest sphere top, of radius the largest distance of a sphere surface from
    that axis. ``porosity_compact`` counts the union volume (overlaps once),
    ``porosity_nominal_compact`` the summed sphere volumes.
    """
    c = largest_cluster(snapshot)
    if c.empty:  # every particle lost
        return dict.fromkeys(("compact_particles", "compact_height", "compact_radius",
                              "porosity_compact", "porosity_nominal_compact"))
    r = c["radius"].to_numpy(float)
    x, y, z = (c[k].to_numpy(float) for k in ("x", "y", "z"))
    rho = np.hypot(x - x.mean(), y - y.mean()) + r
    z_bottom, z_top = float((z - r).min()), float((z + r).max())
    radius = float(rho.max())
    volume = math.pi * radius**2 * (z_top - z_bottom)
    return {
        "compact_particles": len(c),
        "compact_height": z_top - z_bottom,
        "compact_radius": radius,
        "porosity_compact": 1.0 - solid_volume(c, z_bottom, z_top) / volume,
        "porosity_nominal_compact": nominal_porosity(sphere_volume(c), volume),
    }


def eliminated_percent(c1: int, c2: int) -> float | None:
    """Contacts lost between the two counting instants, percent of the first (paper §2.3)."""
    return 100.0 * (c1 - c2) / c1 if c1 else None


def particles_lost(final: pd.DataFrame, n0: int) -> int:
    """Particles of the ``n0`` not in the final snapshot, or in it below the lower punch face
    (z = 0) minus one diameter, or with a non-finite height."""
    z = final["z"].to_numpy(float)
    kept = np.isfinite(z) & (z > -2.0 * final["radius"].to_numpy(float))
    return n0 - int(kept.sum())


def bed_top(snapshot: pd.DataFrame) -> float:
    """Height of the highest sphere top [m]."""
    return float((snapshot["z"] + snapshot["radius"]).max())

