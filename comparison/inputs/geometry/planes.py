"""Flat walls of the contact scenarios: a plane's basis and a square as two triangles.

Both simulators' contact scenes and the scenario layout build their walls from these.
"""

from __future__ import annotations

import numpy as np
import trimesh

from comparison.inputs.geometry.stl import stl_text

Vector = tuple[float, float, float]


def plane_basis(normal: Vector) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normal ``n`` and two unit in-plane vectors ``u``, ``w`` with u x w = n."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    helper = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = np.cross(helper, n)
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    return n, u, w


def square_mesh_vertices(
    centre: Vector, normal: Vector, half_size: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (4, 3) and faces (2, 3) of a square of side 2·half_size.

    The square lies in the plane through ``centre`` with unit normal ``normal``;
    both triangles are wound counter-clockwise seen from the side ``normal``
    points to, and they share the diagonal from corner ``-u-w`` to ``+u+w``
    (see :func:`plane_basis`).
    """
    if not half_size > 0:
        raise ValueError(f"half_size must be > 0 (got {half_size!r})")
    _, u, w = plane_basis(normal)
    c = np.asarray(centre, dtype=float)
    h = float(half_size)
    vertices = np.array(
        [c - h * u - h * w, c + h * u - h * w, c + h * u + h * w, c - h * u + h * w]
    )
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return vertices, faces


def square_mesh_stl(centre: Vector, normal: Vector, half_size: float, name: str = "wall") -> str:
    """ASCII STL text of :func:`square_mesh_vertices` (via
    :func:`~comparison.inputs.geometry.stl.stl_text`)."""
    vertices, faces = square_mesh_vertices(centre, normal, half_size)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)
    return stl_text(mesh, name)
