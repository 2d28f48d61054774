"""LIGGGHTS 3.8.0's mesh topology and sphere–mesh contact geometry, in numpy.

The active edges and corners of a triangle mesh and the contacts LIGGGHTS counts
(one per sphere and coplanar surface, the nearest); the rules are in
``docs/engines.md`` (Walls) and ``docs/yade-cohesion.md``. numpy only: it runs
inside YADE, and is unit-tested without it (``tests/test_walls.py``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: LIGGGHTS ``EPSILON_CURVATURE``: faces whose normals differ by less are coplanar.
CURVATURE = 1.0 - 1.0e-5
#: Feature codes of :func:`closest_points`.
FACE, EDGE0, EDGE1, EDGE2, CORNER0, CORNER1, CORNER2 = range(7)

_VERTEX = re.compile(r"^\s*vertex\s+(\S+)\s+(\S+)\s+(\S+)", re.MULTILINE)

#: Barycentric margin of the face test in :func:`find_contacts` (relative to the
#: triangle's edges): a projection this close outside a triangle counts as on it.
FACE_MARGIN = 1e-12


def read_ascii_stl(path: str | Path) -> np.ndarray:
    """Triangles ``(m, 3, 3)`` of an ASCII STL file, in file order."""
    text = Path(path).read_text()
    values = np.array(_VERTEX.findall(text), dtype=float)
    if values.size == 0 or len(values) % 3:
        raise ValueError(f"{path}: not an ASCII STL with whole triangles")
    return values.reshape(-1, 3, 3)


@dataclass(frozen=True)
class Topology:
    """Active edges and corners of a triangle mesh, and its coplanar surfaces."""

    triangles: np.ndarray  #: (m, 3, 3), file order
    normals: np.ndarray  #: (m, 3) unit normals (right hand of node 0 -> 1 -> 2)
    edge_active: np.ndarray  #: (m, 3) bool; edge j runs from node j to node j+1
    corner_active: np.ndarray  #: (m, 3) bool
    surface: np.ndarray  #: (m,) id of the coplanar surface of each triangle


def topology(triangles: np.ndarray, *, decimals: int = 12) -> Topology:
    """LIGGGHTS's mesh topology of ``triangles`` (see the module doc)."""
    tri = np.asarray(triangles, dtype=float)
    m = len(tri)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = n / np.linalg.norm(n, axis=1)[:, None]
    keys = [tuple(v) for v in np.round(tri.reshape(-1, 3), decimals).tolist()]
    node_id: dict[tuple[float, ...], int] = {}
    nodes = np.array([node_id.setdefault(k, len(node_id)) for k in keys]).reshape(m, 3)
    edges: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for t in range(m):
        for j in range(3):
            a, b = int(nodes[t, j]), int(nodes[t, (j + 1) % 3])
            edges.setdefault((min(a, b), max(a, b)), []).append((t, j))
    edge_active = np.ones((m, 3), dtype=bool)
    parent = list(range(m))

    def find(t: int) -> int:
        while parent[t] != t:
            parent[t] = parent[parent[t]]
            t = parent[t]
        return t

    for users in edges.values():
        for x in range(len(users)):
            for y in range(x + 1, len(users)):
                (t1, j1), (t2, j2) = sorted((users[x], users[y]))
                if abs(float(normals[t1] @ normals[t2])) >= CURVATURE:
                    edge_active[t1, j1] = edge_active[t2, j2] = False
                    parent[find(t1)] = find(t2)
                else:  # the later triangle keeps the edge
                    edge_active[t1, j1] = False
                    edge_active[t2, j2] = True
    corner_active = np.zeros((m, 3), dtype=bool)
    at_node: dict[int, list[tuple[int, int]]] = {}
    for t in range(m):
        for j in range(3):
            at_node.setdefault(int(nodes[t, j]), []).append((t, j))
    for users in at_node.values():
        any_active = any(edge_active[t, j] or edge_active[t, (j - 1) % 3] for t, j in users)
        vecs = []  # (unit vector along the edge, far node) of every edge at the node
        for t, j in users:
            for k in (j, (j - 1) % 3):
                a, b = tri[t, k], tri[t, (k + 1) % 3]
                far = int(nodes[t, (k + 1) % 3] if k == j else nodes[t, k])
                d = b - a
                vecs.append((d / np.linalg.norm(d), far))
        colinear = any(
            abs(float(u @ w)) > CURVATURE and fu != fw
            for x, (u, fu) in enumerate(vecs)
            for (w, fw) in vecs[x + 1 :]
        )
        if any_active and not colinear:
            t, j = max(users)
            corner_active[t, j] = True
    roots = [find(t) for t in range(m)]
    _, surface = np.unique(roots, return_inverse=True)
    return Topology(tri, normals, edge_active, corner_active, surface.astype(np.int64))


def closest_points(
    p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points ``(k, 3)`` of triangles ``abc`` to points ``p`` and their feature.

    Rows are independent (all arrays ``(k, 3)``). The feature is :data:`FACE`,
    ``EDGE0 + j`` (edge node j -> j+1) or ``CORNER0 + j`` (Ericson's Voronoi
    regions; for triangles without an obtuse angle the same features as
    LIGGGHTS's barycentric classification).
    """
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c

    def dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ij->i", u, v)

    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    conds = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
    ]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
        v, w = vb * denom, vc * denom
    # q = a + s ab + t ac; the first region that holds wins (Ericson's order), so the
    # regions are applied from the last to the first
    feature = np.full(len(p), FACE)
    s, t = v, w
    for cond, code, s_k, t_k in reversed(
        [
            (conds[0], CORNER0, 0.0, 0.0),
            (conds[1], CORNER1, 1.0, 0.0),
            (conds[2], EDGE0, t_ab, 0.0),
            (conds[3], CORNER2, 0.0, 1.0),
            (conds[4], EDGE2, 0.0, t_ac),
            (conds[5], EDGE1, 1.0 - t_bc, t_bc),
        ]
    ):
        feature = np.where(cond, code, feature)
        s = np.where(cond, s_k, s)
        t = np.where(cond, t_k, t)
    q = a + ab * s[:, None] + ac * t[:, None]
    return q, feature


def feature_active(topo: Topology, tri: np.ndarray, feature: np.ndarray) -> np.ndarray:
    """Whether LIGGGHTS counts a contact with ``feature`` of triangles ``tri``."""
    out = feature == FACE
    edge = (feature >= EDGE0) & (feature <= EDGE2)
    corner = feature >= CORNER0
    out[edge] = topo.edge_active[tri[edge], feature[edge] - EDGE0]
    out[corner] = topo.corner_active[tri[corner], feature[corner] - CORNER0]
    return out


@dataclass
class Contacts:
    """The contacts of one step with one mesh (rows: sphere–surface pairs)."""

    sphere: np.ndarray
    triangle: np.ndarray
    point: np.ndarray  #: (k, 3) closest point on the mesh
    normal: np.ndarray  #: (k, 3) unit, from the wall to the sphere centre
    overlap: np.ndarray


def _empty_contacts() -> Contacts:
    return Contacts(
        np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)),
        np.zeros(0),
    )  # fmt: skip


def find_contacts(
    topo: Topology,
    n_surfaces: int,
    x: np.ndarray,
    radius: np.ndarray,
    s: np.ndarray,
    t: np.ndarray,
    geom: tuple[np.ndarray, ...],
    offset: np.ndarray,
) -> tuple[Contacts, np.ndarray]:
    """The LIGGGHTS contacts among candidate rows (sphere ``s``, triangle ``t`` of ``topo``).

    ``geom`` holds each row's triangle in the mesh's own frame (node a, edges ab and
    ac, unit normal, ab·ab, ab·ac, ac·ac and the inverse Gram determinant), ``offset``
    where that frame is, ``(3,)`` or per row ``(len(s), 3)``. The closest point is the
    projection onto the triangle's plane where it falls inside the triangle (a face
    contact, the common case), else :func:`closest_points`; a row farther from the
    plane than its radius cannot touch and is dropped first. Returns the contacts
    (one per sphere and coplanar surface: the nearest) and the row of each.
    """
    if s.size == 0:
        return _empty_contacts(), np.zeros(0, np.int64)
    a, ab, ac, nrm, bb, bc, cc, inv = geom
    off = np.broadcast_to(offset, (s.size, 3))
    p = x[s] - off
    ap = p - a
    h = np.einsum("ij,ij->i", ap, nrm)  # signed distance from the plane
    rows = np.flatnonzero(np.abs(h) < radius[s])
    if rows.size == 0:
        return _empty_contacts(), rows
    if rows.size < s.size:
        s, t, p, ap, h, off = s[rows], t[rows], p[rows], ap[rows], h[rows], off[rows]
        a, ab, ac, nrm = a[rows], ab[rows], ac[rows], nrm[rows]
        bb, bc, cc, inv = bb[rows], bc[rows], cc[rows], inv[rows]
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    v = (cc * d1 - bc * d2) * inv
    w = (bb * d2 - bc * d1) * inv
    # inside the triangle, or on its boundary within round-off: a projection onto a shared
    # vertex or edge (the fan's centre) may lie 1e-16 outside every triangle there, and
    # the shared features are inactive, so without the margin the contact is lost
    eps = FACE_MARGIN
    face = (v >= -eps) & (w >= -eps) & (v + w <= 1.0 + eps)
    q = p - h[:, None] * nrm
    dist = np.abs(h)
    hit = dist < radius[s]
    edge = np.flatnonzero(~face)
    if edge.size:  # edges and corners: Ericson's regions, LIGGGHTS's active features
        qe, feat = closest_points(p[edge], a[edge], a[edge] + ab[edge], a[edge] + ac[edge])
        q[edge] = qe
        ge = p[edge] - qe
        dist[edge] = np.sqrt(np.einsum("ij,ij->i", ge, ge))
        hit[edge] = (dist[edge] < radius[s[edge]]) & feature_active(topo, t[edge], feat)
    hit &= dist > 0.0
    if not hit.any():
        return _empty_contacts(), np.zeros(0, np.int64)
    hit_rows = np.flatnonzero(hit)
    s, t, q, dist = s[hit_rows], t[hit_rows], q[hit_rows], dist[hit_rows]
    gap = p[hit_rows] - q
    # one contact per sphere and coplanar surface: the nearest
    key = s * n_surfaces + topo.surface[t]
    order = np.lexsort((dist, key))
    key = key[order]
    first = np.concatenate(([True], key[1:] != key[:-1]))
    sel = order[first]
    contacts = Contacts(
        s[sel], t[sel], q[sel] + off[hit_rows[sel]], gap[sel] / dist[sel, None],
        radius[s[sel]] - dist[sel],
    )  # fmt: skip
    return contacts, rows[hit_rows[sel]]
