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
    feature = np.select(conds, [CORNER0, CORNER1, EDGE0, CORNER2, EDGE2, EDGE1], FACE)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
        v, w = vb * denom, vc * denom
    q = np.select(
        [feature[:, None] == f for f in (CORNER0, CORNER1, EDGE0, CORNER2, EDGE2, EDGE1)],
        [a, b, a + t_ab[:, None] * ab, c, a + t_ac[:, None] * ac, b + t_bc[:, None] * (c - b)],
        a + ab * v[:, None] + ac * w[:, None],
    )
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
        self._centre = tri.mean(axis=1)
        self._bound = np.linalg.norm(tri - self._centre[:, None, :], axis=2).max(axis=1)
        self._n_surfaces = int(self.topo.surface.max()) + 1 if len(tri) else 0

    # ---------------------------------------------------------- candidates

    def _rebuild(self, x: np.ndarray, radius: np.ndarray) -> None:
        """Sphere–triangle pairs closer than r + skin (x: (n, 3) sphere centres).

        Also keeps each candidate's triangle in the mesh's own frame (the STL
        position): node a, edges ab and ac, unit normal and the inverse of the
        edges' Gram determinant, so that a step needs only the sphere centres.
        """
        p = x - self.offset  # sphere centres in the mesh's frame
        d = np.linalg.norm(p[:, None, :] - self._centre[None, :, :], axis=2)
        s, t = np.nonzero(d < self._bound[None, :] + radius[:, None] + self.skin)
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
        empty = Contacts(
            np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)),
            np.zeros(0),
        )  # fmt: skip
        if s.size == 0:
            return empty
        a, ab, ac, nrm, bb, bc, cc, inv = self._cand_geom
        p = x[s] - self.offset
        ap = p - a
        h = np.einsum("ij,ij->i", ap, nrm)  # signed distance from the plane
        near = np.flatnonzero(np.abs(h) < radius[s])
        if near.size == 0:
            return empty
        if near.size < s.size:
            s, t, p, ap, h = s[near], t[near], p[near], ap[near], h[near]
            a, ab, ac, nrm = a[near], ab[near], ac[near], nrm[near]
            bb, bc, cc, inv = bb[near], bc[near], cc[near], inv[near]
        d1 = np.einsum("ij,ij->i", ab, ap)
        d2 = np.einsum("ij,ij->i", ac, ap)
        v = (cc * d1 - bc * d2) * inv
        w = (bb * d2 - bc * d1) * inv
        face = (v >= 0.0) & (w >= 0.0) & (v + w <= 1.0)
        q = p - h[:, None] * nrm
        dist = np.abs(h)
        hit = dist < radius[s]
        off = np.flatnonzero(~face)
        if off.size:  # edges and corners: Ericson's regions, LIGGGHTS's active features
            qo, feat = closest_points(p[off], a[off], a[off] + ab[off], a[off] + ac[off])
            q[off] = qo
            go = p[off] - qo
            dist[off] = np.sqrt(np.einsum("ij,ij->i", go, go))
            hit[off] = (dist[off] < radius[s[off]]) & feature_active(self.topo, t[off], feat)
        hit &= dist > 0.0
        if not hit.any():
            return empty
        s, t, q, dist = s[hit], t[hit], q[hit], dist[hit]
        gap = p[hit] - q
        # one contact per sphere and coplanar surface: the nearest
        key = s * self._n_surfaces + self.topo.surface[t]
        order = np.lexsort((dist, key))
        key = key[order]
        first = np.concatenate(([True], key[1:] != key[:-1]))
        sel = order[first]
        return Contacts(
            s[sel], t[sel], q[sel] + self.offset, gap[sel] / dist[sel, None],
            radius[s[sel]] - dist[sel],
        )  # fmt: skip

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
        k = c.sphere.size
        if update:
            self.n_contacts = k
        if k == 0:
            if update:
                self.force = np.zeros(3)
                self.radial_force = 0.0
                self._hist_key = np.zeros(0, dtype=np.int64)
                self._hist_shear = np.zeros((0, 3))
            return np.zeros((0, 3)), np.zeros((0, 3))
        mat = self.material
        s, en, delta = c.sphere, c.normal, c.overlap
        r = radius[s]
        w = np.asarray(omega, dtype=float).reshape(k, 3)
        vrel = v[s] - self.velocity
        vn = np.einsum("ij,ij->i", vrel, en)
        vt = vrel - vn[:, None] * en
        cr = r - 0.5 * delta
        vtr = vt - cr[:, None] * np.cross(w, en)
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
            fcoh = np.asarray(
                laws.cohesion_force(mat.law, mat.cohesion_energy_density, delta, r), float
            )
        cap_mode = mat.cap if mat.cohesion_energy_density > 0.0 else "hertz"
        cap = np.asarray(laws.coulomb_cap(mat.friction, fn, fcoh, cap_mode), float)
        # shear history per (sphere, surface)
        key = s * self._n_surfaces + self.topo.surface[c.triangle]
        shear = np.zeros((k, 3))
        if self._hist_key.size:
            idx = np.searchsorted(self._hist_key, key)
            idx = np.minimum(idx, self._hist_key.size - 1)
            found = self._hist_key[idx] == key
            shear[found] = self._hist_shear[idx[found]]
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
        tq = -cr[:, None] * np.cross(en, ft)
        if update:
            order = np.argsort(key)
            self._hist_key = key[order]
            self._hist_shear = shear[order]
            self.force = -f.sum(axis=0)
            rxy = c.point[:, :2]
            rn = np.linalg.norm(rxy, axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                radial = np.where(rn > 0.0, np.einsum("ij,ij->i", -f[:, :2], rxy) / rn, 0.0)
            self.radial_force = float(radial.sum())
        return f, tq
