"""Particle–mesh contacts computed as LIGGGHTS 3.8.0 computes them, for YADE scenes.

YADE's ``Ig2_Facet_Sphere_ScGeom`` gives a sphere one contact per facet within
reach, edges and vertices included. LIGGGHTS's ``fix wall/gran`` on a mesh does
not: its mesh topology marks edges and corners *active* or not, and a contact
whose closest point lies on an inactive edge or corner is skipped. So a sphere
pressed into a polygonal die wall gets one contact per side it touches plus an
edge contact only where the shared edge belongs to the neighbouring side;
YADE's facets give it every side and edge within reach. This module computes
the LIGGGHTS contacts in numpy so that the die of a YADE scene meets the
particles exactly as the LIGGGHTS mesh does (see ``docs/engines.md``).

Topology (LIGGGHTS ``surface_mesh_I.h``), from the triangles in file order:

* two triangles sharing an edge are *coplanar* when ``|n_a · n_b| >= 1 - 1e-5``
  (``EPSILON_CURVATURE``); then the shared edge is inactive in both; otherwise
  it is active only in the triangle that comes later in the file;
* an edge no other triangle shares stays active;
* a corner is active only in the last triangle (in file order) that has it, and
  only if one of the edges at it is active and no two different edges at it are
  colinear.

Contact (``tri_mesh_I.h``, ``fix_wall_gran.cpp``, ``fix_contact_history_mesh``):
the closest point of the triangle to the sphere centre; a face contact always
counts; an edge or corner contact only if active. Coplanar triangles share one
contact history (LIGGGHTS copies it when a face contact moves to a coplanar
neighbour), so contacts are kept per *surface* (a set of coplanar neighbours),
at most one per sphere and surface: the nearest.

Force (LIGGGHTS ``normal_model_hertz.h``, ``tangential_model_history.h``,
``surface_model_default.h``): R* = r, m* = m, Y* and G* from the particle and
wall materials, Fn = kn δ − γn vn (clipped at >= 0 only with ``clip``), the shear
displacement s += v_t dt with the normal part projected out, Ft = −kt s capped
at μ|Fn| (or μ|Fn − F_coh| with cohesion and ``hertz_minus_cohesion``; when
sliding Ft is rescaled, s = −Ft/kt and no damping is added, else Ft −= γt v_t),
lever r − δ/2 for the spin part of v_t and for the torque. The mesh moves as a
rigid body (a translation read from one of its YADE facets each step).

numpy only (it runs inside YADE); pure functions are unit-tested without YADE.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comparison import laws

#: LIGGGHTS ``EPSILON_CURVATURE``: faces whose normals differ by less are coplanar.
CURVATURE = 1.0 - 1.0e-5
#: Feature codes of :func:`closest_points`.
FACE, EDGE0, EDGE1, EDGE2, CORNER0, CORNER1, CORNER2 = range(7)

_VERTEX = re.compile(r"^\s*vertex\s+(\S+)\s+(\S+)\s+(\S+)", re.MULTILINE)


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


@dataclass(frozen=True)
class WallMaterial:
    """Elastic constants and contact parameters of a wall against the particles."""

    young: float
    poisson: float
    friction: float  #: μ particle–wall
    restitution: float
    cohesion_energy_density: float = 0.0  #: k on particle–wall contacts (0: none)
    law: str = "none"
    cap: str = "hertz"
    clip: bool = False  #: clip Hertz + damping at >= 0 (LIGGGHTS ``limitForce on``)


@dataclass
class Contacts:
    """The contacts of one step with one mesh (rows: sphere–surface pairs)."""

    sphere: np.ndarray
    triangle: np.ndarray
    point: np.ndarray  #: (k, 3) closest point on the mesh
    normal: np.ndarray  #: (k, 3) unit, from the wall to the sphere centre
    overlap: np.ndarray


@dataclass
class MeshWall:
    """One LIGGGHTS mesh (a die part) as seen by the particles of a YADE scene.

    ``triangles`` are in the position of the STL file; the mesh then moves by
    ``offset`` (set each step by the caller) with velocity ``velocity``.
    Forces and torques on the spheres are computed by :meth:`forces`; the
    reaction on the mesh of the last call is in :attr:`force` (and the sum of its
    components along the outward horizontal direction of each contact point in
    :attr:`radial_force`).
    """

    name: str
    topo: Topology
    material: WallMaterial
    skin: float
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radial_force: float = 0.0
    n_contacts: int = 0
    rebuilds: int = 0
    _cand_s: np.ndarray | None = None
    _cand_t: np.ndarray | None = None
    _ref_x: np.ndarray | None = None
    _ref_offset: np.ndarray | None = None
    _cand_geom: tuple[np.ndarray, ...] = ()
    _hist_key: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    _hist_shear: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        tri = self.topo.triangles
        self._lo = tri.min(axis=1)
        self._hi = tri.max(axis=1)
        self._n_surfaces = int(self.topo.surface.max()) + 1 if len(tri) else 0

    # ---------------------------------------------------------- candidates

    def _rebuild(self, x: np.ndarray, radius: np.ndarray) -> None:
        """Sphere–triangle pairs closer than r + skin (x: (n, 3) sphere centres).

        Also keeps each candidate's triangle in the mesh's own frame (the STL
        position): node a, edges ab and ac, unit normal and the inverse of the
        edges' Gram determinant, so that a step needs only the sphere centres.
        """
        p = x - self.offset  # sphere centres in the mesh's frame
        # pairs within r + skin of the triangle's bounding box (tall die-wall triangles
        # have bounding spheres as large as the die)
        out = np.maximum(self._lo[None, :, :] - p[:, None, :], 0.0)
        out = np.maximum(out, p[:, None, :] - self._hi[None, :, :])
        reach = radius + self.skin
        s, t = np.nonzero(np.einsum("ijk,ijk->ij", out, out) < (reach * reach)[:, None])
        if s.size:
            tri = self.topo.triangles[t]
            q, _ = closest_points(p[s], tri[:, 0], tri[:, 1], tri[:, 2])
            keep = np.linalg.norm(p[s] - q, axis=1) < radius[s] + self.skin
            s, t = s[keep], t[keep]
        tri = self.topo.triangles[t]
        a, ab, ac = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        bb = np.einsum("ij,ij->i", ab, ab)
        bc = np.einsum("ij,ij->i", ab, ac)
        cc = np.einsum("ij,ij->i", ac, ac)
        self._cand_geom = (a, ab, ac, self.topo.normals[t], bb, bc, cc, 1.0 / (bb * cc - bc * bc))
        self._cand_s, self._cand_t = s, t
        self._ref_x = x.copy()
        self._ref_offset = self.offset.copy()
        self.rebuilds += 1

    def _candidates(self, x: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._ref_x is None or self._ref_offset is None:
            self._rebuild(x, radius)
        else:
            moved = float(np.sqrt(np.max(np.einsum("ij,ij->i", x - self._ref_x, x - self._ref_x))))
            moved += float(np.linalg.norm(self.offset - self._ref_offset))
            if moved > 0.5 * self.skin:
                self._rebuild(x, radius)
        assert self._cand_s is not None and self._cand_t is not None
        return self._cand_s, self._cand_t

    # ---------------------------------------------------------- geometry

    def contacts(self, x: np.ndarray, radius: np.ndarray) -> Contacts:
        """The LIGGGHTS contacts of spheres at ``x`` ((n, 3)) with this mesh.

        The closest point is the projection onto the triangle's plane where it
        falls inside the triangle (a face contact, the common case), else
        :func:`closest_points`; a candidate farther from the plane than its
        radius cannot touch and is dropped first.
        """
        s, t = self._candidates(x, radius)
        return find_contacts(
            self.topo, self._n_surfaces, x, radius, s, t, self._cand_geom, self.offset
        )[0]

    # ---------------------------------------------------------- forces

    def forces(
        self,
        c: Contacts,
        v: np.ndarray,
        omega: np.ndarray,
        radius: np.ndarray,
        mass: np.ndarray,
        young: np.ndarray,
        poisson: np.ndarray,
        dt: float,
        *,
        update: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Forces and torques ``(k, 3)`` on the spheres of contacts ``c`` (:meth:`contacts`).

        ``v`` are the (n, 3) sphere velocities v(n − 1/2), ``omega`` the angular
        velocities of the contact rows ``(k, 3)``; ``radius``, ``mass``,
        ``young``, ``poisson`` per sphere. With ``update`` the shear histories
        advance (False: a dry evaluation that changes nothing).
        """
        key = c.sphere * self._n_surfaces + self.topo.surface[c.triangle]
        f, tq, hist_key, hist_shear = contact_forces(
            self.material, c, key, self._hist_key, self._hist_shear, v, omega, self.velocity,
            radius, mass, young, poisson, dt,
        )  # fmt: skip
        if update:
            self.n_contacts = c.sphere.size
            self._hist_key, self._hist_shear = hist_key, hist_shear
            self.force = -f.sum(axis=0)
            self.radial_force = float(radial_components(c.point, f).sum())
        return f, tq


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
    face = (v >= 0.0) & (w >= 0.0) & (v + w <= 1.0)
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


def contact_forces(
    mat: WallMaterial,
    c: Contacts,
    key: np.ndarray,
    hist_key: np.ndarray,
    hist_shear: np.ndarray,
    v: np.ndarray,
    omega: np.ndarray,
    wall_velocity: np.ndarray,
    radius: np.ndarray,
    mass: np.ndarray,
    young: np.ndarray,
    poisson: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """LIGGGHTS's Hertz + shear-history forces and torques ``(k, 3)`` of contacts ``c``.

    ``key`` identifies each contact's history (sphere and surface); ``hist_key``
    (sorted) and ``hist_shear`` are the histories of the last step. ``v`` are the
    (n, 3) sphere velocities v(n − 1/2), ``omega`` the angular velocities of the
    contact rows, ``wall_velocity`` ``(3,)`` or per contact. Returns the forces,
    torques and the new (sorted) histories.
    """
    k = c.sphere.size
    if k == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros((0, 3))
    s, en, delta = c.sphere, c.normal, c.overlap
    r = radius[s]
    w = np.asarray(omega, dtype=float).reshape(k, 3)
    vrel = v[s] - wall_velocity
    vn = np.einsum("ij,ij->i", vrel, en)
    vt = vrel - vn[:, None] * en
    cr = r - 0.5 * delta
    vtr = vt - cr[:, None] * _cross(w, en)
    ystar = laws.effective_young(young[s], poisson[s], mat.young, mat.poisson)
    gstar = laws.effective_shear(young[s], poisson[s], mat.young, mat.poisson)
    sqrtval = np.sqrt(r * delta)
    st = 8.0 * gstar * sqrtval
    m = mass[s]
    fn = np.asarray(
        laws.hertz_normal_force(delta, -vn, ystar, r, m, mat.restitution, clip=mat.clip)
    )
    fcoh = np.zeros(k)
    if mat.cohesion_energy_density > 0.0:
        k_coh = mat.cohesion_energy_density
        fcoh = np.asarray(laws.cohesion_force(mat.law, k_coh, delta, r), float)
    cap_mode = mat.cap if mat.cohesion_energy_density > 0.0 else "hertz"
    cap = np.asarray(laws.coulomb_cap(mat.friction, fn, fcoh, cap_mode), float)
    # shear history per (sphere, surface)
    shear = np.zeros((k, 3))
    if hist_key.size:
        idx = np.minimum(np.searchsorted(hist_key, key), hist_key.size - 1)
        found = hist_key[idx] == key
        shear[found] = hist_shear[idx[found]]
    shear = shear + vtr * dt
    shear -= np.einsum("ij,ij->i", shear, en)[:, None] * en
    ft = -st[:, None] * shear
    ft_mag = np.sqrt(np.einsum("ij,ij->i", ft, ft))
    slide = ft_mag > cap
    if slide.any():
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(ft_mag > 0.0, cap / ft_mag, 0.0)
        ft[slide] *= ratio[slide, None]
        shear[slide] = -ft[slide] / st[slide, None]
    stick = ~slide
    if stick.any():
        gammat = -2.0 * math.sqrt(5.0 / 6.0) * laws.damping_beta(mat.restitution)
        gammat = gammat * np.sqrt(st[stick] * m[stick])
        ft[stick] -= gammat[:, None] * vtr[stick]
    f = (fn - fcoh)[:, None] * en + ft
    tq = -cr[:, None] * _cross(en, ft)
    order = np.argsort(key)
    return f, tq, key[order], shear[order]


def radial_components(point: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Each contact's reaction −f along the outward horizontal direction at ``point``."""
    rxy = point[:, :2]
    rn = np.linalg.norm(rxy, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(rn > 0.0, np.einsum("ij,ij->i", -f[:, :2], rxy) / rn, 0.0)


@dataclass
class MeshGroup:
    """Several :class:`MeshWall` evaluated as one mesh each step (one numpy pass).

    Each wall keeps its own candidates, offset and velocity (set by the caller);
    the group concatenates their candidate rows, finds the contacts and computes
    the forces once, keeps the shear histories (per sphere and surface, the
    surfaces of different walls distinct) and writes each wall's
    :attr:`~MeshWall.force`, :attr:`~MeshWall.radial_force` and
    :attr:`~MeshWall.n_contacts`. The same numbers as the walls one by one.
    """

    walls: list[MeshWall]

    def __post_init__(self) -> None:
        if len({w.material for w in self.walls}) > 1:
            raise ValueError("the walls of a group share one wall material")
        empty = Topology(np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3), bool),
                         np.zeros((0, 3), bool), np.zeros(0, np.int64))  # fmt: skip
        topos = [w.topo for w in self.walls] or [empty]
        sizes = [len(t.triangles) for t in topos]
        self._tri_offset = np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.int64)
        surf = [w._n_surfaces for w in self.walls] or [0]
        surf_offset = np.concatenate(([0], np.cumsum(surf)[:-1])).astype(np.int64)
        self.topo = Topology(
            np.concatenate([t.triangles for t in topos]).reshape(-1, 3, 3),
            np.concatenate([t.normals for t in topos]).reshape(-1, 3),
            np.concatenate([t.edge_active for t in topos]).reshape(-1, 3),
            np.concatenate([t.corner_active for t in topos]).reshape(-1, 3),
            np.concatenate([t.surface + o for t, o in zip(topos, surf_offset, strict=True)]),
        )
        self.n_surfaces = int(sum(surf))
        self.active = [True] * len(self.walls)
        self._rows_key: tuple[Any, ...] | None = None
        self._rows: tuple[Any, ...] = ()
        self._hist_key = np.zeros(0, dtype=np.int64)
        self._hist_shear = np.zeros((0, 3))
        self._wall_of_contact = np.zeros(0, np.int64)

    def remove(self, name: str) -> None:
        """Stop computing the contacts of wall ``name``."""
        for k, w in enumerate(self.walls):
            if w.name == name:
                self.active[k] = False
                w.force, w.radial_force, w.n_contacts = np.zeros(3), 0.0, 0

    def _candidates(self, x: np.ndarray, radius: np.ndarray) -> tuple[Any, ...]:
        live = [k for k, on in enumerate(self.active) if on]
        parts = [(k, *self.walls[k]._candidates(x, radius)) for k in live]
        key = tuple((k, self.walls[k].rebuilds) for k in live)
        if key != self._rows_key:
            s = np.concatenate([p[1] for p in parts] or [np.zeros(0, np.int64)])
            t = np.concatenate([p[2] + self._tri_offset[p[0]] for p in parts]
                               or [np.zeros(0, np.int64)])  # fmt: skip
            wall = np.concatenate([np.full(p[1].size, p[0]) for p in parts]
                                  or [np.zeros(0, np.int64)]).astype(np.int64)  # fmt: skip
            geom = tuple(
                np.concatenate([self.walls[k]._cand_geom[j] for k in live])
                for j in range(8)
            ) if live else ()  # fmt: skip
            self._rows, self._rows_key = (s, t, wall, geom), key
        return self._rows

    def contacts(self, x: np.ndarray, radius: np.ndarray) -> Contacts:
        """The contacts of every active wall (``triangle`` indexes :attr:`topo`)."""
        s, t, wall, geom = self._candidates(x, radius)
        offsets = np.array([w.offset for w in self.walls]).reshape(-1, 3)
        c, rows = find_contacts(self.topo, self.n_surfaces, x, radius, s, t, geom, offsets[wall])
        self._wall_of_contact = wall[rows]
        return c

    def forces(
        self,
        c: Contacts,
        v: np.ndarray,
        omega: np.ndarray,
        radius: np.ndarray,
        mass: np.ndarray,
        young: np.ndarray,
        poisson: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Forces and torques of the last :meth:`contacts`; each wall's reaction updated."""
        wall = self._wall_of_contact
        velocities = np.array([w.velocity for w in self.walls]).reshape(-1, 3)
        key = c.sphere * self.n_surfaces + self.topo.surface[c.triangle]
        mat = self.walls[0].material
        f, tq, self._hist_key, self._hist_shear = contact_forces(
            mat, c, key, self._hist_key, self._hist_shear, v, omega, velocities[wall],
            radius, mass, young, poisson, dt,
        )  # fmt: skip
        n = len(self.walls)
        count = np.bincount(wall, minlength=n)
        radial = np.bincount(wall, weights=radial_components(c.point, f), minlength=n)
        react = [np.bincount(wall, weights=-f[:, j], minlength=n) for j in range(3)]
        for k, w in enumerate(self.walls):
            if self.active[k]:
                w.n_contacts = int(count[k])
                w.force = np.array([react[0][k], react[1][k], react[2][k]])
                w.radial_force = float(radial[k])
        return f, tq


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(k, 3)`` arrays (``np.cross`` costs ~10x on small k)."""
    out = np.empty_like(u)
    out[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    out[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    out[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return out
