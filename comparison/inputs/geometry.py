"""Die-compaction geometry: matrix (die), lower punch and upper punch as triangle meshes.

The three tools are built as inscribed polygons of a chordal tolerance, the way a CAD
exporter turns a cylinder into facets: the polygon vertices lie on the circle and the
largest distance between a chord and the arc (the *sagitta*) is at most the tolerance.
The meshes are built with :mod:`trimesh` (``process=False``, so vertex and face order are
exactly ours) and written as ASCII STL files that both YADE's ``ymport.stl`` and
LIGGGHTS's ``fix mesh/surface`` read.

All lengths are in metres (SI), also inside the STL files.

Conventions
-----------
* The die axis is the z axis; polygon vertex ``k`` of an ``n``-gon of radius ``R`` sits
  at angle ``2 pi k / n`` (vertex 0 on +x) for every tool, so the punch rims coincide with
  the die's vertices when the diameters are equal (no gap at the edge).
* Matrix: open tube (side wall only), normals pointing towards the axis.
* Lower punch: disc at ``lower_punch_z``, normal +z (facing the powder).
* Upper punch: disc at ``upper_punch_z``, normal -z (facing the powder).

Readers (checked against the simulators on this machine, see ``tests/test_geometry.py``)
----------------------------------------------------------------------------------------
* YADE 2023.02a's ``STLImporter`` parses coordinates (ASCII or binary) into 32-bit
  floats, so imported vertices carry a relative error of ~6e-8 (< 1e-9 m for a 30 mm
  die); its facet normals follow the vertex winding of the file.
* LIGGGHTS 3.8.0 parses ASCII STL coordinates as doubles (``atof``) and ignores the facet
  normals. The Debian build also reads binary STL (float32), so ASCII is written for
  precision, not by necessity. ``fix mesh/surface`` warns about elements with an angle
  below 0.5 degrees and stops with an error below its ``curvature`` (default 0.256235
  degrees, i.e. ``acos(1 - 1e-5)``); :func:`min_angle_degrees` tells where a mesh stands.
  The study's tolerances (>= 0.001 mm for a 22 mm x 30 mm die) stay above both limits
  with ``axial_divisions=1``; finer ones need more axial divisions (die wall) or a lower
  ``curvature`` (punch fans beyond ~1400 sides).
"""

from __future__ import annotations

import math
import numbers
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

__all__ = [
    "LIGGGHTS_DEFAULT_CURVATURE_DEG",
    "LIGGGHTS_SOFT_MIN_ANGLE_DEG",
    "MESH_NAMES",
    "DieGeometry",
    "cavity_volume",
    "cross_section_area",
    "die_meshes",
    "die_segments",
    "facet_counts",
    "min_angle_degrees",
    "polygon_area",
    "punch_segments",
    "sagitta",
    "segments_for_tolerance",
    "stl_text",
    "write_die_stls",
    "write_stl",
]

#: LIGGGHTS 3.8.0 warns when a mesh element has an angle below this (degrees).
LIGGGHTS_SOFT_MIN_ANGLE_DEG = 0.5
#: LIGGGHTS 3.8.0's default ``curvature`` (degrees): an element angle below it is an error.
LIGGGHTS_DEFAULT_CURVATURE_DEG = 0.256235

#: Keys of :func:`die_meshes` and stems of the files written by :func:`write_die_stls`.
MESH_NAMES: tuple[str, ...] = ("matrix", "lower_punch", "upper_punch")

#: Relative slack when comparing a sagitta with the tolerance, so that a tolerance equal
#: to the sagitta of ``n`` sides (computed in floating point) gives ``n`` and not ``n + 1``.
_BOUNDARY_RTOL = 1e-12

#: Vertex coordinates are rounded to this many decimals (metres: 1e-15 m). This removes
#: round-off noise such as ``cos(pi/2) * R = 6.7e-19`` and negative zeros, and makes the
#: written files insensitive to last-bit differences of ``sin``/``cos`` between platforms.
_COORD_DECIMALS = 15
#: Decimals kept for the unit facet normals written into the STL file.
_NORMAL_DECIMALS = 12
#: Significant digits of every number in the STL file (round-trips the rounded values).
_STL_FLOAT = "{:.15g}"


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


def _rim(radius: float, n: int) -> np.ndarray:
    """``(n, 2)`` xy of the inscribed ``n``-gon, vertex 0 on +x, counter-clockwise.

    Uses :mod:`math` (the C library) rather than numpy's vectorised kernels, whose last
    bit can depend on the CPU's SIMD extensions.
    """
    xy = np.array(
        [
            (radius * math.cos(2.0 * math.pi * k / n), radius * math.sin(2.0 * math.pi * k / n))
            for k in range(n)
        ],
        dtype=np.float64,
    )
    return xy


def _clean(values: np.ndarray, decimals: int) -> np.ndarray:
    """Round to ``decimals`` and turn negative zeros into zeros."""
    return np.round(np.asarray(values, dtype=np.float64), decimals) + 0.0


def _make_mesh(vertices: np.ndarray, faces: np.ndarray, name: str) -> trimesh.Trimesh:
    mesh = trimesh.Trimesh(
        vertices=_clean(vertices, _COORD_DECIMALS),
        faces=np.asarray(faces, dtype=np.int64),
        process=False,
        validate=False,
        metadata={"name": name},
    )
    _check_mesh(mesh, name)
    return mesh


def _check_mesh(mesh: trimesh.Trimesh, name: str) -> None:
    """Sanity checks every generated mesh must pass (internal consistency)."""
    if len(np.unique(mesh.vertices, axis=0)) != len(mesh.vertices):
        raise AssertionError(f"{name}: duplicate (unmerged) vertices")
    if np.any(mesh.area_faces <= 0.0):
        raise AssertionError(f"{name}: degenerate faces")
    if not mesh.is_winding_consistent:
        raise AssertionError(f"{name}: inconsistent winding")
    unused = np.setdiff1d(np.arange(len(mesh.vertices)), mesh.faces.ravel())
    if unused.size:
        raise AssertionError(f"{name}: unreferenced vertices {unused.tolist()}")


def _tube(radius: float, n: int, z0: float, height: float, rings: int) -> trimesh.Trimesh:
    """Open tube of the ``n``-gon, ``z0`` to ``z0 + height``, ``rings`` rings, inward normals."""
    xy = _rim(radius, n)
    levels = [z0 + height * (j / rings) for j in range(rings + 1)]
    vertices = np.vstack([np.column_stack([xy, np.full(n, z)]) for z in levels])
    k = np.arange(n)
    k1 = (k + 1) % n
    faces = []
    for j in range(rings):
        a = j * n + k  # ring j, vertex k
        b = j * n + k1  # ring j, vertex k+1
        c = (j + 1) * n + k  # ring j+1, vertex k
        d = (j + 1) * n + k1  # ring j+1, vertex k+1
        # (a, c, b) and (b, c, d): counter-clockwise seen from the axis -> inward normals;
        # interleaved per rectangle so faces 2i and 2i+1 form rectangle i of the ring
        faces.append(np.stack([np.column_stack([a, c, b]), np.column_stack([b, c, d])], axis=1))
    return _make_mesh(vertices, np.concatenate(faces).reshape(-1, 3), "matrix")


def _disc(radius: float, n: int, z: float, up: bool, name: str) -> trimesh.Trimesh:
    """Fan-triangulated ``n``-gon disc at height ``z``; normal +z if ``up`` else -z."""
    xy = _rim(radius, n)
    vertices = np.vstack([[0.0, 0.0, z], np.column_stack([xy, np.full(n, z)])])
    k = np.arange(n)
    rim = 1 + k
    rim1 = 1 + (k + 1) % n
    centre = np.zeros(n, dtype=np.int64)
    faces = np.column_stack([centre, rim, rim1] if up else [centre, rim1, rim])
    return _make_mesh(vertices, faces, name)


def die_meshes(geom: DieGeometry) -> dict[str, trimesh.Trimesh]:
    """Triangle meshes of the die (matrix) and both punches.

    Parameters
    ----------
    geom : DieGeometry
        The geometry (metres).

    Returns
    -------
    dict[str, trimesh.Trimesh]
        ``"matrix"``: open tube of the die polygon from ``lower_punch_z`` to
        ``lower_punch_z + die_height``, ``2 n axial_divisions`` faces, normals towards the
        axis. ``"lower_punch"`` / ``"upper_punch"``: fan-triangulated discs (``n`` faces,
        one centre vertex) at ``lower_punch_z`` (normal +z) and ``upper_punch_z``
        (normal -z). The meshes are built with ``process=False``; vertex and face order
        are deterministic.
    """
    n_die = die_segments(geom)
    n_punch = punch_segments(geom)
    return {
        "matrix": _tube(
            geom.die_radius, n_die, geom.lower_punch_z, geom.die_height, geom.axial_divisions
        ),
        "lower_punch": _disc(geom.punch_radius, n_punch, geom.lower_punch_z, True, "lower_punch"),
        "upper_punch": _disc(geom.punch_radius, n_punch, geom.upper_punch_z, False, "upper_punch"),
    }


def facet_counts(meshes: dict[str, trimesh.Trimesh]) -> dict[str, int]:
    """Number of triangles of each mesh, same keys as ``meshes``."""
    return {name: len(mesh.faces) for name, mesh in meshes.items()}


def min_angle_degrees(mesh: trimesh.Trimesh) -> float:
    """Smallest interior angle of all triangles of ``mesh``, in degrees.

    LIGGGHTS 3.8.0 (``fix mesh/surface``) warns about "high aspect ratio" elements below
    0.5 degrees and stops with an error below its ``curvature`` (default 0.256235 degrees)
    unless ``curvature`` is lowered or ``curvature_tolerant yes`` is set; see
    :data:`LIGGGHTS_SOFT_MIN_ANGLE_DEG` and :data:`LIGGGHTS_DEFAULT_CURVATURE_DEG`. More
    ``axial_divisions`` raise the smallest angle of the die wall facets.
    """
    return math.degrees(float(np.min(mesh.face_angles)))


def _fmt(value: float) -> str:
    return _STL_FLOAT.format(value)


def stl_text(mesh: trimesh.Trimesh, name: str | None = None) -> str:
    """The ASCII STL text of ``mesh`` (deterministic formatting).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh; faces are written in order, each with its unit normal.
    name : str, optional
        Solid name; by default ``mesh.metadata["name"]`` or ``"mesh"``.

    Returns
    -------
    str
        ``solid NAME`` ... ``endsolid NAME`` with one ``facet normal`` block per face and
        every number formatted with 15 significant digits.
    """
    if name is None:
        name = str(mesh.metadata.get("name") or "mesh")
    name = "_".join(name.split()) or "mesh"
    vertices = _clean(mesh.vertices, _COORD_DECIMALS)
    normals = _clean(mesh.face_normals, _NORMAL_DECIMALS)
    lines = [f"solid {name}"]
    for face, normal in zip(np.asarray(mesh.faces), normals, strict=True):
        lines.append("  facet normal " + " ".join(_fmt(c) for c in normal))
        lines.append("    outer loop")
        for v in face:
            lines.append("      vertex " + " ".join(_fmt(c) for c in vertices[v]))
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append(f"endsolid {name}")
    return "\n".join(lines) + "\n"


def write_stl(mesh: trimesh.Trimesh, path: str | os.PathLike[str]) -> None:
    """Write ``mesh`` as an ASCII STL file, atomically and byte-for-byte deterministic.

    LIGGGHTS 3.8.0 and YADE 2023.02a both read ASCII STL; lengths are written as they
    are in the mesh (metres). The text goes to a temporary file in the target directory
    which then replaces ``path`` (:func:`os.replace`), so readers never see a partial file.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh to write; the solid name is ``mesh.metadata["name"]`` or the file stem.
    path : str or os.PathLike
        Destination file (its directory must exist).
    """
    path = Path(path)
    name = str(mesh.metadata.get("name") or path.stem)
    data = stl_text(mesh, name).encode("ascii")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_die_stls(geom: DieGeometry, directory: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``matrix.stl``, ``lower_punch.stl`` and ``upper_punch.stl`` into ``directory``.

    Parameters
    ----------
    geom : DieGeometry
        The geometry (metres).
    directory : str or os.PathLike
        Output directory, created if missing.

    Returns
    -------
    dict[str, pathlib.Path]
        Path of each written file, keyed like :func:`die_meshes`.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    for name, mesh in die_meshes(geom).items():
        paths[name] = directory / f"{name}.stl"
        write_stl(mesh, paths[name])
    return paths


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
