"""Inscribed polygons of a chordal tolerance: sides, sagitta, area.

A CAD exporter turns a cylinder into facets so that the polygon vertices lie on the
circle and the largest distance between a chord and the arc (the *sagitta*) is at most
the tolerance; :func:`segments_for_tolerance` gives the fewest sides that do. All
lengths in metres. Standard library only: the study's checks (:mod:`comparison.config`)
and the die geometry (:mod:`comparison.inputs.geometry`) both stand on it.
"""

from __future__ import annotations

import math

#: Relative slack when comparing a sagitta with the tolerance, so that a tolerance equal
#: to the sagitta of ``n`` sides (computed in floating point) gives ``n`` and not ``n + 1``.
_BOUNDARY_RTOL = 1e-12


def sagitta(radius: float, n: int) -> float:
    """Largest chord-to-arc distance of an inscribed regular ``n``-gon.

    Parameters
    ----------
    radius : float
        Circle radius (m).
    n : int
        Number of polygon sides (>= 3).

    Returns
    -------
    float
        ``R (1 - cos(pi / n))``, evaluated as ``2 R sin^2(pi / 2n)`` (no cancellation for
        large ``n``).
    """
    if n < 3:
        raise ValueError(f"a polygon needs at least 3 sides, got n={n}")
    return 2.0 * radius * math.sin(math.pi / (2.0 * n)) ** 2


def segments_for_tolerance(radius: float, tolerance: float, min_segments: int = 3) -> int:
    """Smallest number of sides of an inscribed polygon that meets a chordal tolerance.

    Parameters
    ----------
    radius : float
        Circle radius (m), > 0.
    tolerance : float
        Chordal tolerance (m), > 0: the sagitta ``R (1 - cos(pi / n))`` must not exceed it.
    min_segments : int, optional
        Lower bound on the result (>= 3), by default 3.

    Returns
    -------
    int
        The smallest ``n >= min_segments`` with ``sagitta(radius, n) <= tolerance``. A
        tolerance that equals the sagitta of ``n`` sides, evaluated as
        ``R (1 - cos(pi / n))`` or as ``2 R sin^2(pi / 2n)``, up to a relative 1e-12
        (floating point round-off) counts as met.

    Raises
    ------
    ValueError
        If ``radius <= 0``, ``tolerance <= 0`` (or either is not finite) or
        ``min_segments < 3``.

    Examples
    --------
    >>> segments_for_tolerance(0.011, 1e-5)
    74
    """
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive finite length, got {radius!r}")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a positive finite length, got {tolerance!r}")
    if isinstance(min_segments, bool) or int(min_segments) != min_segments or min_segments < 3:
        raise ValueError(f"min_segments must be an integer >= 3, got {min_segments!r}")
    min_segments = int(min_segments)
    limit = tolerance * (1.0 + _BOUNDARY_RTOL)

    def ok(n: int) -> bool:
        # R (1 - cos(pi/n)) loses digits to cancellation for large n (relative error
        # ~1e-16 n^2); accept n if either evaluation meets the tolerance, so a tolerance
        # computed from either formula for n sides gives exactly n
        direct = radius * (1.0 - math.cos(math.pi / n))
        return min(sagitta(radius, n), direct) <= limit

    # closed form: sagitta = 2 R sin^2(pi / 2n) <= tol  <=>  n >= pi / (2 asin(sqrt(tol / 2R)))
    s = math.sqrt(tolerance / (2.0 * radius))
    n = min_segments if s >= 1.0 else max(min_segments, math.ceil(math.pi / (2.0 * math.asin(s))))
    # the closed form may be off by one at a boundary: settle it with the direct test
    while not ok(n):
        n += 1
    while n > min_segments and ok(n - 1):
        n -= 1
    return n


def polygon_area(radius: float, n: int) -> float:
    """Area of the regular ``n``-gon inscribed in a circle: ``n R^2 sin(2 pi / n) / 2``."""
    return 0.5 * n * radius * radius * math.sin(2.0 * math.pi / n)
