"""The simulation domain of a compaction job: the box both simulators run in.

LIGGGHTS's simulation box (the deck's ``read_data`` file) and the box outside which
YADE takes particles out of the run are the same: the die (both diameters, up to the
highest of die wall, initial gap, retraction gap and factory top) and the particles,
enlarged by :data:`BOX_MARGIN_DIAMETERS` largest particle diameters on every side.
Standard library and numpy only (YADE imports it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

#: Margin of the domain box in largest particle diameters.
BOX_MARGIN_DIAMETERS = 4.0

Vector = tuple[float, float, float]


def domain_box(
    spec: dict[str, Any],
    positions: Sequence[Sequence[float]] | np.ndarray,
    radii: Sequence[float] | np.ndarray,
) -> tuple[Vector, Vector]:
    """``(lo, hi)`` corners of the job's domain box [m] (module doc).

    ``spec`` is ``setup.json``'s ``spec`` (its geometry, factory and process), the
    particles are given by their centres ``positions`` (n, 3) and ``radii`` (n,).
    """
    g, f, p = spec["geometry"], spec["factory"], spec["process"]
    r_die = max(g["die_diameter"], g["punch_diameter"]) / 2.0
    top = max(g["die_height"], g["initial_gap"], p["retraction_gap"], f["top"])
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    rad = np.asarray(radii, dtype=float).reshape(-1, 1)
    lo = np.minimum([-r_die, -r_die, 0.0], (pos - rad).min(axis=0))
    hi = np.maximum([r_die, r_die, top], (pos + rad).max(axis=0))
    margin = BOX_MARGIN_DIAMETERS * (2.0 * float(rad.max()))
    return _vector(lo - margin), _vector(hi + margin)


def _vector(a: np.ndarray) -> Vector:
    return float(a[0]), float(a[1]), float(a[2])
