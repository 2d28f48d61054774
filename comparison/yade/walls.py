"""LIGGGHTS 3.8.0's particle–mesh forces for YADE scenes: :class:`MeshWall`, :class:`MeshGroup`.

Hertz + shear-history forces of the contacts :mod:`comparison.yade.mesh` finds, so
that the die of a YADE scene meets the particles exactly as the LIGGGHTS mesh does
(the force model: ``docs/yade-cohesion.md``). Two implementations of the per-step work
(``method``): ``"numpy"``, the reference (numpy only), and ``"kernels"``, the compiled
kernels of :mod:`comparison.yade.wall_kernels` (numba; the same numbers, ~14x faster a
step); ``"auto"`` (the default) takes the kernels when numba imports. The candidate
rebuild's pair search is a kernel too, the candidates' geometry numpy in both. It runs
inside YADE; unit-tested without it (``tests/test_walls.py``,
``tests/test_wall_kernels.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comparison import laws
from comparison.yade import wall_kernels as wk
from comparison.yade.bodies import accumulate
from comparison.yade.mesh import FACE_MARGIN, Contacts, Topology, closest_points, find_contacts

#: The implementations of the per-step work (``MeshWall.method``, ``MeshGroup.method``).
METHODS = ("auto", "kernels", "numpy")


def resolve_method(method: str) -> str:
    """``"kernels"`` or ``"numpy"``: ``"auto"`` is the kernels when numba is importable."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; allowed: {', '.join(METHODS)}")
    if method == "auto":
        return "kernels" if wk.NUMBA else "numpy"
    return method


def _f64(a: Any) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (no copy when it is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def _i64(a: Any) -> np.ndarray:
    """``a`` as a C-contiguous int64 array (no copy when it is one)."""
    return np.ascontiguousarray(a, dtype=np.int64)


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
class MeshWall:
    """One LIGGGHTS mesh (a die part) as seen by the particles of a YADE scene.

    ``triangles`` are in the position of the STL file; the mesh then moves by
    ``offset`` (set each step by the caller) with velocity ``velocity``.
    Forces and torques on the spheres are computed by :meth:`forces`; the
    reaction on the mesh of the last call is in :attr:`force` (and the sum of its
    components along the outward horizontal direction of each contact point in
    :attr:`radial_force`). ``method``: :data:`METHODS` (:func:`resolve_method`; the
    resolved one is kept).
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
    method: str = field(default="auto", kw_only=True)

    def __post_init__(self) -> None:
        self.method = resolve_method(self.method)
        tri = self.topo.triangles
        self._lo = _f64(tri.min(axis=1))
        self._hi = _f64(tri.max(axis=1))
        self._tri = _f64(tri).reshape(-1, 3, 3)
        self._n_surfaces = int(self.topo.surface.max()) + 1 if len(tri) else 0
        # the kernels' flat copies: candidate rows (set by _rebuild) and topology
        self._cand_flat = np.zeros((0, wk.GEOM_COLUMNS))
        self._cand_wall = np.zeros(0, np.int64)
        self._feature_ok = wk.feature_table(self.topo.edge_active, self.topo.corner_active)
        self._surface = _i64(self.topo.surface)
        self._kernel_material = _KernelMaterial()

    # ---------------------------------------------------------- candidates

    def _rebuild(self, x: np.ndarray, radius: np.ndarray, *, kernels: bool = False) -> None:
        """Sphere–triangle pairs closer than r + skin (x: (n, 3) sphere centres).

        Also keeps each candidate's triangle in the mesh's own frame (the STL
        position): node a, edges ab and ac, unit normal and the inverse of the
        edges' Gram determinant, so that a step needs only the sphere centres.
        ``kernels``: the pairs by :func:`~comparison.yade.wall_kernels.candidate_pairs`
        (``x`` and ``radius`` then C-contiguous float64), else numpy.
        """
        p = x - self.offset  # sphere centres in the mesh's frame
        reach = radius + self.skin
        if kernels:
            s, t = wk.candidate_pairs(p, reach, self._lo, self._hi, self._tri)
        else:
            # pairs within r + skin of the triangle's bounding box (tall die-wall triangles
            # have bounding spheres as large as the die)
            out = np.maximum(self._lo[None, :, :] - p[:, None, :], 0.0)
            out = np.maximum(out, p[:, None, :] - self._hi[None, :, :])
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
        self._cand_s, self._cand_t = _i64(s), _i64(t)
        self._cand_flat = wk.flat_geometry(self._cand_geom)
        self._cand_wall = np.zeros(s.size, np.int64)
        self._ref_x = x.copy()
        self._ref_offset = self.offset.copy()
        self.rebuilds += 1

    def _candidates(
        self, x: np.ndarray, radius: np.ndarray, *, kernels: bool | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The candidate rows, rebuilt when spheres and wall have moved half the skin.

        ``kernels``: the displacement by :func:`~comparison.yade.wall_kernels.displacement`
        (``x`` then C-contiguous float64) or numpy; None: as :attr:`method`.
        """
        if kernels is None:
            kernels = self.method == "kernels"
        if self._ref_x is None or self._ref_offset is None:
            self._rebuild(x, radius, kernels=kernels)
        else:
            if kernels:
                moved = wk.displacement(
                    x, self._ref_x, _f64(self.offset), _f64(self._ref_offset)
                )
            else:
                d = x - self._ref_x
                moved = float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d))))
                moved += float(np.linalg.norm(self.offset - self._ref_offset))
            if moved > 0.5 * self.skin:
                self._rebuild(x, radius, kernels=kernels)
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
        if self.method == "numpy":
            s, t = self._candidates(x, radius)
            return find_contacts(
                self.topo, self._n_surfaces, x, radius, s, t, self._cand_geom, self.offset
            )[0]
        x, radius = _f64(x), _f64(radius)
        s, t = self._candidates(x, radius, kernels=True)
        sphere, tri, point, normal, overlap, _ = wk.find_contacts(
            x, radius, s, t, self._cand_wall, self._cand_flat, _f64(self.offset).reshape(1, 3),
            self._feature_ok, self._surface, self._n_surfaces, FACE_MARGIN,
        )  # fmt: skip
        return Contacts(sphere, tri, point, normal, overlap)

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
        if self.method == "numpy":
            key = c.sphere * self._n_surfaces + self.topo.surface[c.triangle]
            f, tq, hist_key, hist_shear = contact_forces(
                self.material, c, key, self._hist_key, self._hist_shear, v, omega,
                self.velocity, radius, mass, young, poisson, dt,
            )  # fmt: skip
            if update:
                self.n_contacts = c.sphere.size
                self._hist_key, self._hist_shear = hist_key, hist_shear
                self.force = -f.sum(axis=0)
                self.radial_force = float(radial_components(c.point, f).sum())
            return f, tq
        k = c.sphere.size
        if k == 0:
            if update:
                self.n_contacts = 0
                self._hist_key, self._hist_shear = np.zeros(0, np.int64), np.zeros((0, 3))
                self.force, self.radial_force = np.zeros(3), 0.0
            return np.zeros((0, 3)), np.zeros((0, 3))
        f, tq, hist_key, hist_shear, radial, _, react, _ = _kernel_forces(
            self._kernel_material, self.material, c, np.zeros(k, np.int64), v, omega,
            _f64(self.velocity).reshape(1, 3), radius, mass, young, poisson, self._surface,
            self._n_surfaces, self._hist_key, self._hist_shear, dt, 1,
        )  # fmt: skip
        if update:
            self.n_contacts = k
            self._hist_key, self._hist_shear = hist_key, hist_shear
            self.force = react[0]
            self.radial_force = float(wk.pairwise_sum(radial))  # numpy's order of .sum()
        return f, tq


class _KernelMaterial:
    """A wall material as the arguments of :func:`.wall_kernels.contact_forces` (cached)."""

    def __init__(self) -> None:
        self.of: WallMaterial | None = None
        self.args: tuple[np.ndarray, int, int, bool] = (np.zeros(6), 0, 0, False)

    def get(self, mat: WallMaterial) -> tuple[np.ndarray, int, int, bool]:
        """``(material, law, cap, clip)`` of ``mat``; the errors of the numpy code."""
        if mat is not self.of:
            gdamp = -2.0 * math.sqrt(5.0 / 6.0) * laws.damping_beta(mat.restitution)
            k_coh = float(mat.cohesion_energy_density)
            law, area_coef = wk.LAW_NONE, 0.0
            cap_mode = "hertz"
            if k_coh > 0.0:
                laws.check_law(mat.law)
                cap_mode = mat.cap
                if mat.law == "sjkr":
                    law = wk.LAW_SJKR
                elif mat.law in laws.WALL_AREA_FACTOR:
                    law, area_coef = wk.LAW_LINEAR_AREA, laws.WALL_AREA_FACTOR[mat.law] * math.pi
            laws.coulomb_cap(mat.friction, 0.0, 0.0, cap_mode)  # an unknown cap raises
            cap = wk.CAP_HERTZ if cap_mode == "hertz" else wk.CAP_HERTZ_MINUS_COHESION
            material = np.array(
                [mat.young, mat.poisson, mat.friction, gdamp, k_coh, area_coef], dtype=np.float64
            )
            self.args, self.of = (material, law, cap, bool(mat.clip)), mat
        return self.args


def _kernel_forces(
    cache: _KernelMaterial,
    mat: WallMaterial,
    c: Contacts,
    wall: np.ndarray,
    v: np.ndarray,
    omega: np.ndarray,
    wall_velocity: np.ndarray,
    radius: np.ndarray,
    mass: np.ndarray,
    young: np.ndarray,
    poisson: np.ndarray,
    surface: np.ndarray,
    n_surfaces: int,
    hist_key: np.ndarray,
    hist_shear: np.ndarray,
    dt: float,
    n_walls: int,
) -> tuple[np.ndarray, ...]:
    """:func:`.wall_kernels.contact_forces` of contacts ``c`` (k > 0), arguments converted."""
    k = c.sphere.size
    material, law, cap, clip = cache.get(mat)
    return wk.contact_forces(  # type: ignore[no-any-return]
        _i64(c.sphere), _i64(c.triangle), _f64(c.normal), _f64(c.overlap), _f64(c.point),
        _i64(wall), _f64(v), _f64(omega).reshape(k, 3), wall_velocity, _f64(radius),
        _f64(mass), _f64(young), _f64(poisson), surface, n_surfaces, _i64(hist_key),
        _f64(hist_shear).reshape(-1, 3), material, law, cap, clip, float(dt), n_walls,
    )  # fmt: skip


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
    ``method``: :data:`METHODS`, for the group's pass (the walls' own are not used).
    """

    walls: list[MeshWall]
    method: str = "auto"

    def __post_init__(self) -> None:
        self.method = resolve_method(self.method)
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
        self._feature_ok = wk.feature_table(self.topo.edge_active, self.topo.corner_active)
        self._surface = _i64(self.topo.surface)
        self._kernel_material = _KernelMaterial()
        self._offsets = np.zeros((len(self.walls), 3))
        self._velocities = np.zeros((len(self.walls), 3))

    def remove(self, name: str) -> None:
        """Stop computing the contacts of wall ``name``."""
        for k, w in enumerate(self.walls):
            if w.name == name:
                self.active[k] = False
                w.force, w.radial_force, w.n_contacts = np.zeros(3), 0.0, 0

    def _candidates(self, x: np.ndarray, radius: np.ndarray) -> tuple[Any, ...]:
        kernels = self.method == "kernels"
        live = [k for k, on in enumerate(self.active) if on]
        parts = [(k, *self.walls[k]._candidates(x, radius, kernels=kernels)) for k in live]
        key = tuple((k, self.walls[k].rebuilds) for k in live)
        if key != self._rows_key:
            s = np.concatenate([p[1] for p in parts] or [np.zeros(0, np.int64)])
            t = np.concatenate([p[2] + self._tri_offset[p[0]] for p in parts]
                               or [np.zeros(0, np.int64)])  # fmt: skip
            wall = np.concatenate([np.full(p[1].size, p[0]) for p in parts]
                                  or [np.zeros(0, np.int64)]).astype(np.int64)  # fmt: skip
            if kernels:  # one (k, 16) array (wall_kernels.flat_geometry)
                geom: Any = np.concatenate(
                    [self.walls[k]._cand_flat for k in live] or [np.zeros((0, wk.GEOM_COLUMNS))]
                )
                s, t = _i64(s), _i64(t)
            else:
                geom = tuple(
                    np.concatenate([self.walls[k]._cand_geom[j] for k in live])
                    for j in range(8)
                ) if live else ()  # fmt: skip
            self._rows, self._rows_key = (s, t, wall, geom), key
        return self._rows

    def contacts(self, x: np.ndarray, radius: np.ndarray) -> Contacts:
        """The contacts of every active wall (``triangle`` indexes :attr:`topo`)."""
        if self.method == "numpy":
            s, t, wall, geom = self._candidates(x, radius)
            offsets = np.array([w.offset for w in self.walls]).reshape(-1, 3)
            c, rows = find_contacts(
                self.topo, self.n_surfaces, x, radius, s, t, geom, offsets[wall]
            )
            self._wall_of_contact = wall[rows]
            return c
        x, radius = _f64(x), _f64(radius)
        s, t, wall, geom = self._candidates(x, radius)
        offsets = self._offsets
        for k, w in enumerate(self.walls):
            offsets[k] = w.offset
        sphere, tri, point, normal, overlap, rows = wk.find_contacts(
            x, radius, s, t, wall, geom, offsets, self._feature_ok, self._surface,
            self.n_surfaces, FACE_MARGIN,
        )  # fmt: skip
        self._wall_of_contact = wall[rows]
        return Contacts(sphere, tri, point, normal, overlap)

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
        if self.method == "kernels":
            return self._kernel_forces(c, v, omega, radius, mass, young, poisson, dt)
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

    def step(
        self,
        x: np.ndarray,
        v: np.ndarray,
        omega: np.ndarray,
        radius: np.ndarray,
        mass: np.ndarray,
        young: np.ndarray,
        poisson: np.ndarray,
        dt: float,
        fx: np.ndarray,
        tq: np.ndarray,
    ) -> None:
        """:meth:`contacts` and :meth:`forces` of spheres at ``x`` (n, 3), the forces and
        torques added to ``fx`` and ``tq`` (n, 3) per sphere; ``omega`` (n, 3) every
        sphere's spin. With the kernels one compiled call
        (:func:`.wall_kernels.group_forces`), the same numbers."""
        if self.method != "kernels":
            c = self.contacts(x, radius)
            f, t = self.forces(c, v, omega[c.sphere], radius, mass, young, poisson, dt)
            if c.sphere.size:
                accumulate(fx, c.sphere, f.T)
                accumulate(tq, c.sphere, t.T)
            return
        x, radius = _f64(x), _f64(radius)
        s, t, wall, geom = self._candidates(x, radius)
        for k, w in enumerate(self.walls):
            self._offsets[k] = w.offset
            self._velocities[k] = w.velocity
        material, law, cap, clip = self._kernel_material.get(self.walls[0].material)
        self._hist_key, self._hist_shear, count, react, radial = wk.group_forces(
            x, _f64(v), _f64(omega), radius, _f64(mass), _f64(young), _f64(poisson), s, t,
            wall, geom, self._offsets, self._velocities, self._feature_ok, self._surface,
            self.n_surfaces, FACE_MARGIN, self._hist_key, self._hist_shear, material, law,
            cap, clip, float(dt), fx, tq,
        )  # fmt: skip
        self._publish(count, react, radial)

    def _publish(self, count: np.ndarray, react: np.ndarray, radial: np.ndarray) -> None:
        """Each active wall's contact count, reaction and radial force (rows per wall)."""
        for k, w in enumerate(self.walls):
            if self.active[k]:
                w.n_contacts = int(count[k])
                w.force = react[k]
                w.radial_force = float(radial[k])

    def _kernel_forces(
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
        """:meth:`forces` by :func:`.wall_kernels.contact_forces`."""
        n = len(self.walls)
        if c.sphere.size == 0:
            f, tq = np.zeros((0, 3)), np.zeros((0, 3))
            self._hist_key, self._hist_shear = np.zeros(0, np.int64), np.zeros((0, 3))
            count, react, radial = np.zeros(n, np.int64), np.zeros((n, 3)), np.zeros(n)
        else:
            velocities = self._velocities
            for k, w in enumerate(self.walls):
                velocities[k] = w.velocity
            f, tq, self._hist_key, self._hist_shear, _, count, react, radial = _kernel_forces(
                self._kernel_material, self.walls[0].material, c, self._wall_of_contact, v,
                omega, velocities, radius, mass, young, poisson, self._surface,
                self.n_surfaces, self._hist_key, self._hist_shear, dt, n,
            )  # fmt: skip
        self._publish(count, react, radial)
        return f, tq


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(k, 3)`` arrays (``np.cross`` costs ~10x on small k)."""
    out = np.empty_like(u)
    out[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    out[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    out[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return out
