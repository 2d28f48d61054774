"""Compiled kernels of the per-step mesh-wall work of :mod:`comparison.yade.walls`.

The numpy code of :mod:`comparison.yade.mesh` and :mod:`comparison.yade.walls` makes
some forty small-array numpy calls a step; for the few hundred wall contacts of a die
bed that costs as much as a YADE step. These kernels do the same per-step work in one
pass each over flat contiguous arrays:

* :func:`displacement`: how far the spheres and a wall have moved since its last
  candidate rebuild, and :func:`candidate_pairs`, the rebuild's sphere–triangle pairs
  (``MeshWall._rebuild``; the candidates' geometry stays numpy);
* :func:`find_contacts`: the LIGGGHTS contacts among the candidate rows (projection,
  closest point, feature activity, one contact per sphere and coplanar surface);
* :func:`contact_forces`: Hertz + damping + shear history (looked up and updated by
  key), cohesion, the Coulomb cap, torques, and per wall the reaction, the radial force
  and the contact count;
* :func:`group_forces`: the two in one call, the forces added to the spheres' (the
  callback's step of its walls);
* :func:`pairwise_sum`: numpy's summation order of a 1-D ``sum``.

Each kernel repeats the numpy code's floating-point operations in the same order,
including the order in which numpy's ``einsum("ij,ij->i")`` sums three columns
(``(x0 y0 + x2 y2) + x1 y1``, numpy 1.24 and 2.4), so the results are the numpy
results bit for bit on those versions (``tests/test_wall_kernels.py`` checks them to
1e-12). Where the numpy code sums over contacts the kernels do too, in the same order.

The kernels are plain Python functions decorated with numba's ``njit(cache=True)``
when numba imports. The compiled code is cached next to this file, in
``__pycache__/numba-<numba version>/`` (:data:`CACHE_DIR`; ``NUMBA_CACHE_DIR``, when
set, wins): numba's own cache files are named by the Python version only, so Debian's
numba 0.56 (YADE's ``/usr/bin/python3``) and the virtualenv's numba, both on Python 3.11,
would each recompile (~10 s) whenever the other had run last. Without numba the
kernels stay plain Python (correct, ~100x slower than the numpy code) and importing
this module warns. :data:`NUMBA` says which; ``MeshWall`` and ``MeshGroup``
use their numpy code when it is False. Inside YADE (Debian's ``/usr/bin/python3``):
``apt-get install python3-numba``; in a virtualenv: ``pip install numba``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

_F = TypeVar("_F", bound=Callable[..., Any])

try:
    import numba
    from numba import njit as _njit
    from numba.core import config as _numba_config
except ImportError:  # the kernels stay plain Python
    _njit = None

#: Whether the kernels are compiled (numba imported).
NUMBA: bool = _njit is not None
#: Where numba caches the compiled kernels, one directory per numba version (None: no numba).
CACHE_DIR: Path | None = (
    Path(__file__).resolve().parent / "__pycache__" / f"numba-{numba.__version__}"
    if NUMBA else None
)  # fmt: skip

if not NUMBA:
    warnings.warn(
        "numba is not importable: the mesh-wall kernels of comparison.yade.wall_kernels run "
        "as plain Python (slow; MeshWall and MeshGroup use their numpy code instead). "
        "Install numba: `apt-get install python3-numba` for YADE's /usr/bin/python3, "
        "`pip install numba` in a virtualenv.",
        RuntimeWarning,
        stacklevel=2,
    )

#: Feature codes (as :mod:`comparison.yade.mesh`).
FACE, EDGE0, EDGE1, EDGE2, CORNER0, CORNER1, CORNER2 = range(7)
#: Columns of a candidate row's geometry (:func:`flat_geometry`): node a, edges ab and
#: ac, unit normal, ab·ab, ab·ac, ac·ac, inverse Gram determinant.
GEOM_COLUMNS = 16
#: Cohesion laws against a wall (:func:`contact_forces` ``law``).
LAW_NONE, LAW_SJKR, LAW_LINEAR_AREA = 0, 1, 2
#: Friction caps (:func:`contact_forces` ``cap``).
CAP_HERTZ, CAP_HERTZ_MINUS_COHESION = 0, 1


def compiled(fn: _F) -> _F:
    """``njit(cache=True, error_model="numpy")`` of ``fn``, or ``fn`` itself without numba.

    ``error_model="numpy"``: a division by zero gives inf/nan as in the numpy code (a
    degenerate triangle's unused branch) rather than raising. Either way the plain
    function is ``.py_func``.
    """
    if _njit is None:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    # the cache is located when the dispatcher is made: CACHE_DIR just for that, unless the
    # user has set NUMBA_CACHE_DIR (numba then caches there and falls back to its own
    # places when the directory cannot be written)
    ours = not _numba_config.CACHE_DIR
    if ours:
        _numba_config.CACHE_DIR = str(CACHE_DIR)
    try:
        return _njit(cache=True, error_model="numpy")(fn)  # type: ignore[no-any-return]
    finally:
        if ours:
            _numba_config.CACHE_DIR = ""


def flat_geometry(geom: tuple[np.ndarray, ...]) -> np.ndarray:
    """The candidate geometry tuple of ``MeshWall._rebuild`` as one ``(k, 16)`` array."""
    a, ab, ac, nrm, bb, bc, cc, inv = geom
    out = np.empty((len(bb), GEOM_COLUMNS))
    out[:, 0:3], out[:, 3:6], out[:, 6:9], out[:, 9:12] = a, ab, ac, nrm
    out[:, 12], out[:, 13], out[:, 14], out[:, 15] = bb, bc, cc, inv
    return out


def feature_table(edge_active: np.ndarray, corner_active: np.ndarray) -> np.ndarray:
    """``(m, 7)`` int64: 1 where feature code j of triangle i counts (the face always)."""
    m = len(edge_active)
    out = np.ones((m, 7), dtype=np.int64)
    out[:, EDGE0 : EDGE2 + 1] = np.asarray(edge_active, bool).reshape(m, 3)
    out[:, CORNER0 : CORNER2 + 1] = np.asarray(corner_active, bool).reshape(m, 3)
    return out


@compiled
def displacement(
    x: np.ndarray, ref_x: np.ndarray, offset: np.ndarray, ref_offset: np.ndarray
) -> float:
    """Largest sphere displacement since ``ref_x`` plus the wall's since ``ref_offset``.

    As ``MeshWall._candidates``: sqrt(max |x − ref_x|²) + |offset − ref_offset|.
    """
    big = 0.0
    for i in range(x.shape[0]):
        d0 = x[i, 0] - ref_x[i, 0]
        d1 = x[i, 1] - ref_x[i, 1]
        d2 = x[i, 2] - ref_x[i, 2]
        d = (d0 * d0 + d2 * d2) + d1 * d1
        if d != d:  # np.max propagates nan
            return d
        if d > big:
            big = d
    o0 = offset[0] - ref_offset[0]
    o1 = offset[1] - ref_offset[1]
    o2 = offset[2] - ref_offset[2]
    return math.sqrt(big) + math.sqrt((o0 * o0 + o1 * o1) + o2 * o2)


@compiled
def candidate_pairs(
    p: np.ndarray, reach: np.ndarray, lo: np.ndarray, hi: np.ndarray, tri: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sphere–triangle pairs within ``reach`` (r + skin) of the triangle, as ``_rebuild``.

    ``p`` (n, 3) sphere centres in the mesh's frame, ``lo``, ``hi`` (m, 3) the triangles'
    bounding boxes, ``tri`` (m, 3, 3). A pair within reach of the box is kept if the
    triangle's closest point (Ericson's, :func:`comparison.yade.mesh.closest_points`) is
    within reach too. Returns the spheres and triangles, sphere-major (``np.nonzero``'s
    order of the (n, m) mask).
    """
    n, m = p.shape[0], lo.shape[0]
    keep = np.zeros((n, m), np.uint8)
    total = 0
    for i in range(n):
        p0, p1, p2 = p[i, 0], p[i, 1], p[i, 2]
        r = reach[i]
        r2 = r * r
        for j in range(m):
            o0 = max(max(lo[j, 0] - p0, 0.0), p0 - hi[j, 0])
            o1 = max(max(lo[j, 1] - p1, 0.0), p1 - hi[j, 1])
            o2 = max(max(lo[j, 2] - p2, 0.0), p2 - hi[j, 2])
            if not (o0 * o0 + o2 * o2) + o1 * o1 < r2:
                continue
            a0, a1, a2 = tri[j, 0, 0], tri[j, 0, 1], tri[j, 0, 2]
            b0, b1, b2 = tri[j, 1, 0], tri[j, 1, 1], tri[j, 1, 2]
            c0, c1, c2 = tri[j, 2, 0], tri[j, 2, 1], tri[j, 2, 2]
            ab0, ab1, ab2 = b0 - a0, b1 - a1, b2 - a2
            ac0, ac1, ac2 = c0 - a0, c1 - a1, c2 - a2
            ap0, ap1, ap2 = p0 - a0, p1 - a1, p2 - a2
            bp0, bp1, bp2 = p0 - b0, p1 - b1, p2 - b2
            cp0, cp1, cp2 = p0 - c0, p1 - c1, p2 - c2
            d1 = (ab0 * ap0 + ab2 * ap2) + ab1 * ap1
            d2 = (ac0 * ap0 + ac2 * ap2) + ac1 * ap1
            d3 = (ab0 * bp0 + ab2 * bp2) + ab1 * bp1
            d4 = (ac0 * bp0 + ac2 * bp2) + ac1 * bp1
            d5 = (ab0 * cp0 + ab2 * cp2) + ab1 * cp1
            d6 = (ac0 * cp0 + ac2 * cp2) + ac1 * cp1
            vc = d1 * d4 - d3 * d2
            vb = d5 * d2 - d1 * d6
            va = d3 * d6 - d5 * d4
            if d1 <= 0 and d2 <= 0:
                ss, tt = 0.0, 0.0
            elif d3 >= 0 and d4 <= d3:
                ss, tt = 1.0, 0.0
            elif vc <= 0 and d1 >= 0 and d3 <= 0:
                ss, tt = d1 / (d1 - d3), 0.0
            elif d6 >= 0 and d5 <= d6:
                ss, tt = 0.0, 1.0
            elif vb <= 0 and d2 >= 0 and d6 <= 0:
                ss, tt = 0.0, d2 / (d2 - d6)
            elif va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
                t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
                ss, tt = 1.0 - t_bc, t_bc
            else:
                denom = 1.0 / (va + vb + vc)
                ss, tt = vb * denom, vc * denom
            g0 = p0 - ((a0 + ab0 * ss) + ac0 * tt)
            g1 = p1 - ((a1 + ab1 * ss) + ac1 * tt)
            g2 = p2 - ((a2 + ab2 * ss) + ac2 * tt)
            if math.sqrt((g0 * g0 + g1 * g1) + g2 * g2) < r:  # np.linalg.norm's order
                keep[i, j] = 1
                total += 1
    s = np.empty(total, np.int64)
    t = np.empty(total, np.int64)
    k = 0
    for i in range(n):
        for j in range(m):
            if keep[i, j]:
                s[k] = i
                t[k] = j
                k += 1
    return s, t


@compiled
def _stable_key_order(key: np.ndarray, sphere: np.ndarray, n: int) -> np.ndarray:
    """``np.argsort(key, kind="stable")`` for ``key = sphere * n_surfaces + surface``."""
    nh = key.shape[0]
    start = np.zeros(n + 1, np.int64)
    for j in range(nh):
        start[sphere[j] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:n].copy()
    order = np.empty(nh, np.int64)
    for j in range(nh):
        order[fill[sphere[j]]] = j
        fill[sphere[j]] += 1
    for i in range(n):  # insertion sort (stable) of each sphere's hits
        lo = start[i]
        for a in range(lo + 1, start[i + 1]):
            cur = order[a]
            kc = key[cur]
            b = a - 1
            while b >= lo and key[order[b]] > kc:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = cur
    return order


@compiled
def find_contacts(
    x: np.ndarray,
    radius: np.ndarray,
    s: np.ndarray,
    t: np.ndarray,
    wall: np.ndarray,
    geom: np.ndarray,
    offsets: np.ndarray,
    feature_ok: np.ndarray,
    surface: np.ndarray,
    n_surfaces: int,
    face_margin: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`comparison.yade.mesh.find_contacts` of candidate rows ``s``, ``t``, ``wall``.

    ``x`` (n, 3) sphere centres, ``radius`` (n,); ``geom`` (k, 16) each row's triangle
    in its mesh's frame (:func:`flat_geometry`), ``offsets`` (walls, 3) where each
    wall's frame is; ``feature_ok`` (m, 7) (:func:`feature_table`) and ``surface``
    (m,) of the triangles ``t`` index. Returns the contacts' sphere, triangle, point,
    normal, overlap and candidate row, sorted by sphere and surface.
    """
    k = s.shape[0]
    h_row = np.empty(k, np.int64)
    h_key = np.empty(k, np.int64)
    h_sphere = np.empty(k, np.int64)
    h_dist = np.empty(k)
    h_q = np.empty((k, 3))
    h_gap = np.empty((k, 3))
    nh = 0
    lo = -face_margin
    hi = 1.0 + face_margin
    for i in range(k):
        si = s[i]
        r = radius[si]
        w = wall[i]
        g = geom[i]
        p0 = x[si, 0] - offsets[w, 0]
        p1 = x[si, 1] - offsets[w, 1]
        p2 = x[si, 2] - offsets[w, 2]
        a0, a1, a2 = g[0], g[1], g[2]
        ap0, ap1, ap2 = p0 - a0, p1 - a1, p2 - a2
        n0, n1, n2 = g[9], g[10], g[11]
        h = (ap0 * n0 + ap2 * n2) + ap1 * n1  # signed distance from the plane
        if not abs(h) < r:
            continue
        ab0, ab1, ab2 = g[3], g[4], g[5]
        ac0, ac1, ac2 = g[6], g[7], g[8]
        e1 = (ab0 * ap0 + ab2 * ap2) + ab1 * ap1
        e2 = (ac0 * ap0 + ac2 * ap2) + ac1 * ap1
        inv = g[15]
        v = (g[14] * e1 - g[13] * e2) * inv
        u = (g[12] * e2 - g[13] * e1) * inv
        if v >= lo and u >= lo and v + u <= hi:  # a face contact
            q0, q1, q2 = p0 - h * n0, p1 - h * n1, p2 - h * n2
            dist = abs(h)
            hit = dist < r
        else:  # edges and corners: Ericson's regions (mesh.closest_points), then activity
            b0, b1, b2 = a0 + ab0, a1 + ab1, a2 + ab2
            c0, c1, c2 = a0 + ac0, a1 + ac1, a2 + ac2
            ab0, ab1, ab2 = b0 - a0, b1 - a1, b2 - a2
            ac0, ac1, ac2 = c0 - a0, c1 - a1, c2 - a2
            bp0, bp1, bp2 = p0 - b0, p1 - b1, p2 - b2
            cp0, cp1, cp2 = p0 - c0, p1 - c1, p2 - c2
            d1 = (ab0 * ap0 + ab2 * ap2) + ab1 * ap1
            d2 = (ac0 * ap0 + ac2 * ap2) + ac1 * ap1
            d3 = (ab0 * bp0 + ab2 * bp2) + ab1 * bp1
            d4 = (ac0 * bp0 + ac2 * bp2) + ac1 * bp1
            d5 = (ab0 * cp0 + ab2 * cp2) + ab1 * cp1
            d6 = (ac0 * cp0 + ac2 * cp2) + ac1 * cp1
            vc = d1 * d4 - d3 * d2
            vb = d5 * d2 - d1 * d6
            va = d3 * d6 - d5 * d4
            if d1 <= 0 and d2 <= 0:
                feat, ss, tt = CORNER0, 0.0, 0.0
            elif d3 >= 0 and d4 <= d3:
                feat, ss, tt = CORNER1, 1.0, 0.0
            elif vc <= 0 and d1 >= 0 and d3 <= 0:
                feat, ss, tt = EDGE0, d1 / (d1 - d3), 0.0
            elif d6 >= 0 and d5 <= d6:
                feat, ss, tt = CORNER2, 0.0, 1.0
            elif vb <= 0 and d2 >= 0 and d6 <= 0:
                feat, ss, tt = EDGE2, 0.0, d2 / (d2 - d6)
            elif va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
                t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
                feat, ss, tt = EDGE1, 1.0 - t_bc, t_bc
            else:
                denom = 1.0 / (va + vb + vc)
                feat, ss, tt = FACE, vb * denom, vc * denom
            q0 = (a0 + ab0 * ss) + ac0 * tt
            q1 = (a1 + ab1 * ss) + ac1 * tt
            q2 = (a2 + ab2 * ss) + ac2 * tt
            g0, g1, g2 = p0 - q0, p1 - q1, p2 - q2
            dist = math.sqrt((g0 * g0 + g2 * g2) + g1 * g1)
            hit = dist < r and feature_ok[t[i], feat] != 0
        if not (hit and dist > 0.0):
            continue
        h_row[nh] = i
        h_sphere[nh] = si
        h_key[nh] = si * n_surfaces + surface[t[i]]
        h_dist[nh] = dist
        h_q[nh, 0], h_q[nh, 1], h_q[nh, 2] = q0, q1, q2
        h_gap[nh, 0], h_gap[nh, 1], h_gap[nh, 2] = p0 - q0, p1 - q1, p2 - q2
        nh += 1
    # one contact per sphere and coplanar surface: the nearest (the first of equals, as
    # numpy's stable lexsort); the hits stably sorted by key (a counting sort by sphere,
    # then by surface within each sphere's few hits: 5x faster than a mergesort)
    order = _stable_key_order(h_key[:nh], h_sphere[:nh], x.shape[0])
    sel = np.empty(nh, np.int64)
    nc = 0
    j = 0
    while j < nh:
        best = order[j]
        key = h_key[best]
        j += 1
        while j < nh and h_key[order[j]] == key:
            if h_dist[order[j]] < h_dist[best]:
                best = order[j]
            j += 1
        sel[nc] = best
        nc += 1
    sphere = np.empty(nc, np.int64)
    triangle = np.empty(nc, np.int64)
    point = np.empty((nc, 3))
    normal = np.empty((nc, 3))
    overlap = np.empty(nc)
    rows = np.empty(nc, np.int64)
    for c in range(nc):
        b = sel[c]
        i = h_row[b]
        si = s[i]
        w = wall[i]
        dist = h_dist[b]
        sphere[c] = si
        triangle[c] = t[i]
        rows[c] = i
        for d in range(3):
            point[c, d] = h_q[b, d] + offsets[w, d]
            normal[c, d] = h_gap[b, d] / dist
        overlap[c] = radius[si] - dist
    return sphere, triangle, point, normal, overlap, rows


@compiled
def contact_forces(
    sphere: np.ndarray,
    triangle: np.ndarray,
    normal: np.ndarray,
    overlap: np.ndarray,
    point: np.ndarray,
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
    material: np.ndarray,
    law: int,
    cap: int,
    clip: bool,
    dt: float,
    n_walls: int,
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    np.ndarray,
]:  # fmt: skip
    """:func:`comparison.yade.walls.contact_forces` and the walls' reactions, in one pass.

    Contacts: ``sphere``, ``triangle`` (indexing ``surface``), ``normal``, ``overlap``,
    ``point`` and ``wall`` (index into ``wall_velocity`` (walls, 3)); ``omega`` (k, 3)
    the spins of the contact rows; ``v``, ``radius``, ``mass``, ``young``, ``poisson``
    per sphere. ``hist_key`` (sorted) and ``hist_shear`` the histories of the last step.
    ``material``: wall Young's modulus, Poisson's ratio, μ, the damping factor
    −2 sqrt(5/6) β, the cohesion energy density k (0: none) and the wall-area factor
    times π of the linear-area laws; ``law`` (:data:`LAW_NONE` ...), ``cap``
    (:data:`CAP_HERTZ` ...), ``clip``.

    Returns the forces and torques (k, 3), the new sorted history keys and shears, the
    radial component of each contact's reaction (k,), and per wall the contact count,
    the reaction (walls, 3) and the radial force (sums in contact order, as
    ``np.bincount``).
    """
    k = sphere.shape[0]
    e_w, nu_w, mu, gdamp, k_coh, area_coef = (
        material[0], material[1], material[2], material[3], material[4], material[5],
    )  # fmt: skip
    f = np.empty((k, 3))
    tq = np.empty((k, 3))
    key = np.empty(k, np.int64)
    shear = np.empty((k, 3))
    radial = np.empty(k)
    count = np.zeros(n_walls, np.int64)
    react = np.zeros((n_walls, 3))
    radial_sum = np.zeros(n_walls)
    nh = hist_key.shape[0]
    w_term = (1.0 - nu_w * nu_w) / e_w
    g_term = 2.0 * (2.0 - nu_w) * (1.0 + nu_w) / e_w
    for c in range(k):
        si = sphere[c]
        kc = si * n_surfaces + surface[triangle[c]]
        key[c] = kc
        en0, en1, en2 = normal[c, 0], normal[c, 1], normal[c, 2]
        delta = overlap[c]
        r = radius[si]
        w0, w1, w2 = omega[c, 0], omega[c, 1], omega[c, 2]
        wl = wall[c]
        vr0 = v[si, 0] - wall_velocity[wl, 0]
        vr1 = v[si, 1] - wall_velocity[wl, 1]
        vr2 = v[si, 2] - wall_velocity[wl, 2]
        vn = (vr0 * en0 + vr2 * en2) + vr1 * en1
        vt0, vt1, vt2 = vr0 - vn * en0, vr1 - vn * en1, vr2 - vn * en2
        cr = r - 0.5 * delta
        x0 = w1 * en2 - w2 * en1  # omega × en
        x1 = w2 * en0 - w0 * en2
        x2 = w0 * en1 - w1 * en0
        vtr0, vtr1, vtr2 = vt0 - cr * x0, vt1 - cr * x1, vt2 - cr * x2
        e_p, nu_p = young[si], poisson[si]
        ystar = 1.0 / ((1.0 - nu_p * nu_p) / e_p + w_term)
        gstar = 1.0 / (2.0 * (2.0 - nu_p) * (1.0 + nu_p) / e_p + g_term)
        st = 8.0 * gstar * math.sqrt(r * delta)
        m = mass[si]
        # Hertz + damping (laws.hertz_normal_force)
        pos = delta if delta > 0.0 else 0.0
        sq = math.sqrt(r * pos)
        sn = 2.0 * ystar * sq
        kn = 4.0 / 3.0 * ystar * sq
        fn = kn * pos + gdamp * math.sqrt(sn * m) * -vn
        if clip and fn < 0.0:
            fn = 0.0
        if not delta > 0.0:
            fn = 0.0
        # cohesion (laws.cohesion_force against a wall)
        fcoh = 0.0
        if k_coh > 0.0 and delta > 0.0:
            if law == LAW_SJKR:
                d = r - pos
                fcoh = k_coh * (math.pi * (r * r - d * d))
            elif law == LAW_LINEAR_AREA:
                fcoh = k_coh * (area_coef * r * pos)
        if cap == CAP_HERTZ_MINUS_COHESION:
            fcap = mu * abs(fn - fcoh)
        else:
            fcap = mu * abs(fn)
        # shear history per (sphere, surface): binary search of the sorted keys
        s0 = s1 = s2 = 0.0
        lo, hi = 0, nh
        while lo < hi:
            mid = (lo + hi) // 2
            if hist_key[mid] < kc:
                lo = mid + 1
            else:
                hi = mid
        if lo < nh and hist_key[lo] == kc:
            s0, s1, s2 = hist_shear[lo, 0], hist_shear[lo, 1], hist_shear[lo, 2]
        s0, s1, s2 = s0 + vtr0 * dt, s1 + vtr1 * dt, s2 + vtr2 * dt
        sn_ = (s0 * en0 + s2 * en2) + s1 * en1
        s0, s1, s2 = s0 - sn_ * en0, s1 - sn_ * en1, s2 - sn_ * en2
        ft0, ft1, ft2 = -st * s0, -st * s1, -st * s2
        ft_mag = math.sqrt((ft0 * ft0 + ft2 * ft2) + ft1 * ft1)
        if ft_mag > fcap:  # sliding: the force rescaled to the cap, no damping
            ratio = fcap / ft_mag if ft_mag > 0.0 else 0.0
            ft0, ft1, ft2 = ft0 * ratio, ft1 * ratio, ft2 * ratio
            s0, s1, s2 = -ft0 / st, -ft1 / st, -ft2 / st
        else:
            gammat = gdamp * math.sqrt(st * m)
            ft0, ft1, ft2 = ft0 - gammat * vtr0, ft1 - gammat * vtr1, ft2 - gammat * vtr2
        shear[c, 0], shear[c, 1], shear[c, 2] = s0, s1, s2
        fnet = fn - fcoh
        f0, f1, f2 = fnet * en0 + ft0, fnet * en1 + ft1, fnet * en2 + ft2
        f[c, 0], f[c, 1], f[c, 2] = f0, f1, f2
        tq[c, 0] = -cr * (en1 * ft2 - en2 * ft1)  # −cr (en × ft)
        tq[c, 1] = -cr * (en2 * ft0 - en0 * ft2)
        tq[c, 2] = -cr * (en0 * ft1 - en1 * ft0)
        # the reaction −f on the wall, and its outward horizontal component
        px, py = point[c, 0], point[c, 1]
        rn = math.sqrt(px * px + py * py)
        rad = (-f0 * px + -f1 * py) / rn if rn > 0.0 else 0.0
        radial[c] = rad
        count[wl] += 1
        react[wl, 0] += -f0
        react[wl, 1] += -f1
        react[wl, 2] += -f2
        radial_sum[wl] += rad
    # the histories sorted by key (find_contacts gives them sorted already)
    for c in range(1, k):
        if key[c] < key[c - 1]:
            order = np.argsort(key)
            key = key[order]
            shear = shear[order]
            break
    return f, tq, key, shear, radial, count, react, radial_sum


@compiled
def group_forces(
    x: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    radius: np.ndarray,
    mass: np.ndarray,
    young: np.ndarray,
    poisson: np.ndarray,
    s: np.ndarray,
    t: np.ndarray,
    wall: np.ndarray,
    geom: np.ndarray,
    offsets: np.ndarray,
    wall_velocity: np.ndarray,
    feature_ok: np.ndarray,
    surface: np.ndarray,
    n_surfaces: int,
    face_margin: float,
    hist_key: np.ndarray,
    hist_shear: np.ndarray,
    material: np.ndarray,
    law: int,
    cap: int,
    clip: bool,
    dt: float,
    fx: np.ndarray,
    tq: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of a group of walls: :func:`find_contacts`, :func:`contact_forces`, and the
    forces and torques added to ``fx`` and ``tq`` (n, 3) per sphere.

    The arguments of the two kernels (``w`` (n, 3) the spheres' spins, ``wall_velocity``
    (walls, 3)); each sphere's contacts are summed first, in contact order, then added
    (``np.bincount`` and ``+=``: the numbers of ``MeshGroup.contacts`` + ``forces`` +
    ``bodies.accumulate``). Returns the new history keys and shears and per wall the
    contact count, the reaction and the radial force.
    """
    n_walls = offsets.shape[0]
    sphere, triangle, point, normal, overlap, rows = find_contacts(
        x, radius, s, t, wall, geom, offsets, feature_ok, surface, n_surfaces, face_margin
    )
    k = sphere.shape[0]
    if k == 0:
        return (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(n_walls, np.int64),
                np.zeros((n_walls, 3)), np.zeros(n_walls))  # fmt: skip
    wall_of = np.empty(k, np.int64)
    spin = np.empty((k, 3))
    for c in range(k):
        wall_of[c] = wall[rows[c]]
        for d in range(3):
            spin[c, d] = w[sphere[c], d]
    f, torque, key, shear, _, count, react, radial = contact_forces(
        sphere, triangle, normal, overlap, point, wall_of, v, spin, wall_velocity, radius,
        mass, young, poisson, surface, n_surfaces, hist_key, hist_shear, material, law, cap,
        clip, dt, n_walls,
    )  # fmt: skip
    n = fx.shape[0]
    for out, add in ((fx, f), (tq, torque)):
        acc = np.zeros((n, 3))
        for c in range(k):
            for d in range(3):
                acc[sphere[c], d] += add[c, d]
        for i in range(n):
            for d in range(3):
                out[i, d] += acc[i, d]
    return key, shear, count, react, radial


@compiled
def pairwise_sum(a: np.ndarray) -> float:
    """``a.sum()`` of a contiguous 1-D float64 array in numpy's order (pairwise, blocks of 8)."""
    n = a.shape[0]
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        r = np.empty(8)
        for j in range(8):
            r[j] = a[j]
        i = 8
        end = n - n % 8
        while i < end:
            for j in range(8):
                r[j] += a[i + j]
            i += 8
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            res += a[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return pairwise_sum(a[:n2]) + pairwise_sum(a[n2:])
