"""The die-compaction set-up: die, lower punch and upper punch (:class:`DieGeometry`), the
sides of their polygons at its tolerance, the cavity's cross-section and volume.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from comparison.polygon import polygon_area, segments_for_tolerance


def _check_length(name: str, value: float, *, positive: bool = True) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"DieGeometry.{name} must be a number in metres, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"DieGeometry.{name} must be finite, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"DieGeometry.{name} must be > 0 (metres), got {value!r}")


@dataclass(frozen=True)
class DieGeometry:
    """Die, lower punch and upper punch of a cylindrical die-compaction set-up (metres).

    Parameters
    ----------
    die_diameter : float
        Cavity diameter (m), e.g. 0.022. The die wall is the inscribed polygon of this
        circle.
    die_height : float
        Height of the matrix wall above the lower punch face (m), e.g. 0.030.
    punch_diameter : float
        Diameter of both punches (m), <= ``die_diameter``; e.g. 0.022.
    lower_punch_z : float
        Height of the lower punch face, which is also the bottom of the die wall (m).
    upper_punch_z : float
        Initial height of the upper punch face (m), > ``lower_punch_z``; e.g. 0.025.
        It may lie above the top of the die wall (an open die during filling).
    tolerance : float
        Chordal tolerance of the facetting (m), e.g. 1e-5 for 0.01 mm.
    axial_divisions : int, optional
        Number of rings the die wall is split into along the axis (same surface, more and
        shorter facets with tighter bounding boxes), by default 1.

    Notes
    -----
    When ``punch_diameter < die_diameter`` the punch polygon has its own number of sides;
    if the punch circle is wider than the die polygon's inscribed circle some punch rim
    vertices then lie slightly outside the die wall. Neither simulator lets meshes interact
    with each other, so this is only a cosmetic overlap of at most the tolerance.
    """

    die_diameter: float
    die_height: float
    punch_diameter: float
    lower_punch_z: float
    upper_punch_z: float
    tolerance: float
    axial_divisions: int = 1

    def __post_init__(self) -> None:
        for name in ("die_diameter", "die_height", "punch_diameter", "tolerance"):
            _check_length(name, getattr(self, name))
        for name in ("lower_punch_z", "upper_punch_z"):
            _check_length(name, getattr(self, name), positive=False)
        if self.punch_diameter > self.die_diameter:
            raise ValueError(
                f"DieGeometry.punch_diameter ({self.punch_diameter!r} m) must not exceed "
                f"die_diameter ({self.die_diameter!r} m): the punch has to fit into the die"
            )
        if self.upper_punch_z <= self.lower_punch_z:
            raise ValueError(
                f"DieGeometry.upper_punch_z ({self.upper_punch_z!r} m) must be above "
                f"lower_punch_z ({self.lower_punch_z!r} m)"
            )
        if self.tolerance >= 0.5 * self.punch_diameter:
            raise ValueError(
                f"DieGeometry.tolerance ({self.tolerance!r} m) must be smaller than the punch "
                f"radius ({0.5 * self.punch_diameter!r} m); note that lengths are in metres"
            )
        a = self.axial_divisions
        if isinstance(a, bool) or not isinstance(a, int | np.integer) or a < 1:
            raise ValueError(f"DieGeometry.axial_divisions must be an integer >= 1, got {a!r}")

    @property
    def die_radius(self) -> float:
        """Radius of the die circle (m)."""
        return 0.5 * self.die_diameter

    @property
    def punch_radius(self) -> float:
        """Radius of the punch circle (m)."""
        return 0.5 * self.punch_diameter

    @property
    def die_top_z(self) -> float:
        """Height of the top rim of the die wall (m)."""
        return self.lower_punch_z + self.die_height


def die_segments(geom: DieGeometry) -> int:
    """Number of sides of the die polygon for ``geom.tolerance``."""
    return segments_for_tolerance(geom.die_radius, geom.tolerance)


def punch_segments(geom: DieGeometry) -> int:
    """Number of sides of the punch polygons: the die's if the diameters are equal."""
    if geom.punch_diameter == geom.die_diameter:
        return die_segments(geom)
    return segments_for_tolerance(geom.punch_radius, geom.tolerance)


def cross_section_area(geom: DieGeometry) -> float:
    """Cross-section of the die cavity (m^2): the area of the die polygon, not of the circle."""
    return polygon_area(geom.die_radius, die_segments(geom))


def cavity_volume(geom: DieGeometry, gap: float | None = None) -> float:
    """Volume of the die cavity between the punch faces (m^3).

    Parameters
    ----------
    geom : DieGeometry
        The geometry (metres).
    gap : float, optional
        Distance between the punch faces (m), >= 0; by default the initial one,
        ``upper_punch_z - lower_punch_z``.

    Returns
    -------
    float
        ``cross_section_area(geom) * gap``.
    """
    if gap is None:
        gap = geom.upper_punch_z - geom.lower_punch_z
    if not (math.isfinite(gap) and gap >= 0):
        raise ValueError(f"gap must be a finite length >= 0 (metres), got {gap!r}")
    return cross_section_area(geom) * gap
