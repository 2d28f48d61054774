"""The triangle meshes of the matrix (die), lower punch and upper punch.

The meshes are built with :mod:`trimesh` (``process=False``, so vertex and face order are
exactly ours); :mod:`comparison.inputs.geometry.stl` writes them.

Conventions
-----------
* The die axis is the z axis; polygon vertex ``k`` of an ``n``-gon of radius ``R`` sits
  at angle ``2 pi k / n`` (vertex 0 on +x) for every tool, so the punch rims coincide with
  the die's vertices when the diameters are equal (no gap at the edge).
* Matrix: open tube (side wall only), normals pointing towards the axis.
* Lower punch: disc at ``lower_punch_z``, normal +z (facing the powder).
* Upper punch: disc at ``upper_punch_z``, normal -z (facing the powder).
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from comparison.inputs.geometry.die import DieGeometry, die_segments, punch_segments

#: LIGGGHTS 3.8.0 warns when a mesh element has an angle below this (degrees).
LIGGGHTS_SOFT_MIN_ANGLE_DEG = 0.5
#: LIGGGHTS 3.8.0's default ``curvature`` (degrees): an element angle below it is an error.
LIGGGHTS_DEFAULT_CURVATURE_DEG = 0.256235

#: Keys of :func:`die_meshes` and stems of the files written by :func:`write_die_stls`.
MESH_NAMES: tuple[str, ...] = ("matrix", "lower_punch", "upper_punch")

#: Vertex coordinates are rounded to this many decimals (metres: 1e-15 m). This removes
#: round-off noise such as ``cos(pi/2) * R = 6.7e-19`` and negative zeros, and makes the
#: written files insensitive to last-bit differences of ``sin``/``cos`` between platforms.
COORD_DECIMALS = 15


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


def rounded(values: np.ndarray, decimals: int) -> np.ndarray:
    """Round to ``decimals`` and turn negative zeros into zeros."""
    return np.round(np.asarray(values, dtype=np.float64), decimals) + 0.0


def _make_mesh(vertices: np.ndarray, faces: np.ndarray, name: str) -> trimesh.Trimesh:
    mesh = trimesh.Trimesh(
        vertices=rounded(vertices, COORD_DECIMALS),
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


def platen_mesh(x: float, half_width: float, height: float, *, facing: float,
                name: str) -> trimesh.Trimesh:
    """A flat rectangular platen of the diametral test: the plane at ``x``, y from
    ``-half_width`` to ``half_width``, z from 0 to ``height``, two triangles whose normal
    is ``facing`` (+1: +x, -1: -x; towards the die axis)."""
    w, h = half_width, height
    vertices = np.array([[x, -w, 0.0], [x, w, 0.0], [x, w, h], [x, -w, h]])
    faces = np.array([[0, 1, 2], [0, 2, 3]]) if facing > 0 else np.array([[0, 2, 1], [0, 3, 2]])
    return _make_mesh(vertices, faces, name)


def platen_meshes(x: tuple[float, float], half_width: float,
                  height: float) -> dict[str, trimesh.Trimesh]:
    """Both platens (``platen_a`` at ``x[0]`` facing +x, ``platen_b`` at ``x[1]`` facing -x)."""
    return {
        "platen_a": platen_mesh(x[0], half_width, height, facing=1.0, name="platen_a"),
        "platen_b": platen_mesh(x[1], half_width, height, facing=-1.0, name="platen_b"),
    }
