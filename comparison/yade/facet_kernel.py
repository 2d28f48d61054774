"""The compiled sphere–facet pass of the cohesion callback (``--surfaces stl``).

With YADE's own facets the callback computes every sphere–facet contact itself, as it
computes the sphere–sphere ones (:mod:`comparison.yade.kernel`): YADE's collider never
pairs a sphere with a facet (:func:`comparison.yade.engines.install`), so nothing
crosses into YADE per contact.

* :func:`facet_constants` derives, once per facet, the quantities YADE's ``Facet``
  keeps from its three vertices (unit normal, in-plane edge normals, inscribed-circle
  radius, vertex distances and directions from the centre), in YADE's order of
  operations;
* :func:`facet_candidates` lists the (sphere, facet) pairs whose centre lies within
  r + skin of the facet's bounding box (the Verlet list of
  :class:`comparison.yade.facet_pass.FacetPairs`);
* :func:`facet_forces` evaluates the pairs: the contact geometry of YADE 2023.02a's
  ``Ig2_Facet_Sphere_ScGeom(hertzian=True)`` (a contact with the facet's face, one of
  its edges or one of its vertices, on either side of it; no shrinking), the rotation
  of the shear history of ``ScGeom::precompute``, and the Hertz–Mindlin force of
  ``Law2_ScGeom_MindlinPhys_Mindlin`` with the cohesion, cap and clip switches of
  :func:`comparison.yade.kernel.pair_forces`. The facet is body 1 of the contact (the
  normal points from it to the sphere), fixed and massless: m* is the sphere's mass.

Implemented from the behaviour of YADE's source (read, not copied). Compiled with
numba where it imports (:func:`comparison.yade.wall_kernels.compiled`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from comparison.yade.kernel import normal_force, rotate_history, shear_step
from comparison.yade.wall_kernels import compiled

#: Wall law codes of :func:`facet_forces`: no cohesion, an area linear in the overlap
#: (F = coh δ), SJKR's wall disc (F = coh π (r² − (r − δ)²)).
WALL_LAW_NONE, WALL_LAW_LINEAR, WALL_LAW_DISC = 0, 1, 2
#: Friction caps: mu |F_n| (YADE's clipped normal force) or mu |F_n − F_coh|.
CAP_HERTZ, CAP_REDUCED = 0, 1


def _norm(a: np.ndarray) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def facet_constants(
    vertices: Sequence[Sequence[Sequence[float]]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per facet, from its vertices relative to its centre (``shape.vertices``), (F, 3, 3).

    Returns ``normal`` (F, 3) the unit normal (e0 × e1 normalised, e_i = v_(i+1) − v_i),
    ``ne`` (F, 3, 3) the unit in-plane normals of the edges (e_i × normal, pointing out),
    ``icr`` (F,) the inscribed-circle radius (2 area / perimeter), ``vl`` (F, 3) the
    distance of each vertex from the centre and ``vu`` (F, 3, 3) its direction. Scalar
    arithmetic in the order YADE's ``Facet`` uses, so that the contacts agree to the bit.
    """
    v = np.asarray(vertices, dtype=float)
    nf = v.shape[0]
    normal = np.zeros((nf, 3))
    ne = np.zeros((nf, 3, 3))
    icr = np.zeros(nf)
    vl = np.zeros((nf, 3))
    vu = np.zeros((nf, 3, 3))
    for k in range(nf):
        p = [v[k, 0], v[k, 1], v[k, 2]]
        e = [p[1] - p[0], p[2] - p[1], p[0] - p[2]]
        nv = _cross(e[0], e[1])
        twice_area = 2.0 * (0.5 * _norm(nv))
        nv = np.array([nv[0] / twice_area, nv[1] / twice_area, nv[2] / twice_area])
        normal[k] = nv
        for i in range(3):
            q = _cross(e[i], nv)
            s = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
            ne[k, i] = [q[0] / s, q[1] / s, q[2] / s]
            vl[k, i] = _norm(p[i])
            vu[k, i] = [p[i][0] / vl[k, i], p[i][1] / vl[k, i], p[i][2] / vl[k, i]]
        perimeter = _norm(e[0]) + _norm(e[1]) + _norm(e[2])
        d = ne[k, 0, 0] * e[2][0] + ne[k, 0, 1] * e[2][1] + ne[k, 0, 2] * e[2][2]
        icr[k] = _norm(e[0]) * d / perimeter
    return normal, ne, icr, vl, vu


@compiled
def facet_candidates(
    x: np.ndarray, radius: np.ndarray, lo: np.ndarray, hi: np.ndarray, skin: float
) -> tuple[np.ndarray, np.ndarray]:
    """(sphere, facet) pairs, sorted, whose centre is within r + skin of the facet's box.

    ``x`` (n, 3) sphere centres, ``lo``/``hi`` (F, 3) the corners of each facet's
    axis-aligned bounding box (world frame).
    """
    n = x.shape[0]
    nf = lo.shape[0]
    count = 0
    for pass_ in range(2):
        if pass_ == 1:
            ps = np.empty(count, dtype=np.int64)
            pk = np.empty(count, dtype=np.int64)
            count = 0
        for s in range(n):
            reach = radius[s] + skin
            for k in range(nf):
                inside = True
                for c in range(3):
                    if x[s, c] < lo[k, c] - reach or x[s, c] > hi[k, c] + reach:
                        inside = False
                        break
                if inside:
                    if pass_ == 1:
                        ps[count] = s
                        pk[count] = k
                    count += 1
    return ps, pk


@compiled
def facet_forces(
    x: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    radius: np.ndarray,
    mass: np.ndarray,
    fx: np.ndarray,
    fv: np.ndarray,
    fw: np.ndarray,
    fnormal: np.ndarray,
    fne: np.ndarray,
    ficr: np.ndarray,
    fvl: np.ndarray,
    fvu: np.ndarray,
    ps: np.ndarray,
    pk: np.ndarray,
    kno: np.ndarray,
    kso: np.ndarray,
    coh: np.ndarray,
    law: int,
    betan: float,
    betas: float,
    mu: float,
    cap_kind: int,
    clip: bool,
    dt: float,
    fresh: bool,
    shear: np.ndarray,
    normal: np.ndarray,
    live: np.ndarray,
    f: np.ndarray,
    t: np.ndarray,
    ff: np.ndarray,
    ft: np.ndarray,
    out: np.ndarray,
) -> int:
    """Forces and torques of every (sphere ``ps[p]``, facet ``pk[p]``) pair.

    Spheres: ``x``, ``v``, ``w`` (n, 3), ``radius``, ``mass``; facets: centre ``fx``,
    velocity ``fv``, spin ``fw`` (F, 3) and the constants of :func:`facet_constants`
    (the facets do not rotate: their local frame is the world's). Per pair: ``kno`` =
    4/3 E* sqrt(R*), ``kso`` = 8 G* sqrt(R*), ``coh`` the cohesion constant of ``law``;
    the history ``shear`` (m, 3) (YADE's ``shearElastic``, facet = body 1), ``normal``
    (m, 3) the normal of the last step, ``live``. The sphere forces and torques are
    added to ``f``, ``t`` (n, 3), the facets' to ``ff``, ``ft`` (F, 3). ``out`` (m, 6)
    as :func:`comparison.yade.kernel.pair_forces`'s. Returns the number of contacts.
    """
    npairs = ps.shape[0]
    touching = 0
    for p in range(npairs):
        s = ps[p]
        k = pk[p]
        r = radius[s]
        # the branch vector from the facet's centre to the sphere's, and its normal part
        l0 = x[s, 0] - fx[k, 0]
        l1 = x[s, 1] - fx[k, 1]
        l2 = x[s, 2] - fx[k, 2]
        n0 = fnormal[k, 0]
        n1 = fnormal[k, 1]
        n2 = fnormal[k, 2]
        dist_plane = n0 * l0 + n1 * l1 + n2 * l2
        if dist_plane < 0.0:  # the sphere is behind: the normal turns to it
            n0 = -n0
            n1 = -n1
            n2 = -n2
            dist_plane = -dist_plane
        # the centre's projection in the plane, and the edge it is farthest beyond
        c0 = l0 - dist_plane * n0
        c1 = l1 - dist_plane * n1
        c2 = l2 - dist_plane * n2
        best = fne[k, 0, 0] * c0 + fne[k, 0, 1] * c1 + fne[k, 0, 2] * c2
        e = 0
        for i in range(1, 3):
            b = fne[k, i, 0] * c0 + fne[k, i, 1] * c1 + fne[k, i, 2] * c2
            if best < b:
                best = b
                e = i
        icr = ficr[k]
        if best < icr:  # within the face
            pd = r - dist_plane
            nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            n0 = n0 / nn
            n1 = n1 / nn
            n2 = n2 / nn
        else:  # beyond edge e: its nearest point, or one of its end vertices
            shift = icr - best
            c0 = c0 + fne[k, e, 0] * shift
            c1 = c1 + fne[k, e, 1] * shift
            c2 = c2 + fne[k, e, 2] * shift
            prev = 2 if e == 0 else e - 1
            nxt = 0 if e == 2 else e + 1
            if c0 * fne[k, prev, 0] + c1 * fne[k, prev, 1] + c2 * fne[k, prev, 2] > icr:
                c0 = fvu[k, e, 0] * fvl[k, e]
                c1 = fvu[k, e, 1] * fvl[k, e]
                c2 = fvu[k, e, 2] * fvl[k, e]
            elif c0 * fne[k, nxt, 0] + c1 * fne[k, nxt, 1] + c2 * fne[k, nxt, 2] > icr:
                c0 = fvu[k, nxt, 0] * fvl[k, nxt]
                c1 = fvu[k, nxt, 1] * fvl[k, nxt]
                c2 = fvu[k, nxt, 2] * fvl[k, nxt]
            n0 = l0 - c0
            n1 = l1 - c1
            n2 = l2 - c2
            nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            n0 = n0 / nn
            n1 = n1 / nn
            n2 = n2 / nn
            pd = r - nn
        if not pd > 0.0:
            live[p] = False
            for c in range(6):
                out[p, c] = 0.0
            continue
        touching += 1
        # contact point, and its arms from the facet's centre (a) and the sphere's (b)
        lever = r - 0.5 * pd
        cp0 = x[s, 0] - lever * n0
        cp1 = x[s, 1] - lever * n1
        cp2 = x[s, 2] - lever * n2
        a0 = cp0 - fx[k, 0]
        a1 = cp1 - fx[k, 1]
        a2 = cp2 - fx[k, 2]
        b0 = cp0 - x[s, 0]
        b1 = cp1 - x[s, 1]
        b2 = cp2 - x[s, 2]
        # velocity of the sphere's surface against the facet's at the contact point
        us0 = v[s, 0] + (w[s, 1] * b2 - w[s, 2] * b1)  # the sphere's surface
        us1 = v[s, 1] + (w[s, 2] * b0 - w[s, 0] * b2)
        us2 = v[s, 2] + (w[s, 0] * b1 - w[s, 1] * b0)
        uf0 = fv[k, 0] + (fw[k, 1] * a2 - fw[k, 2] * a1)  # the facet's
        uf1 = fv[k, 1] + (fw[k, 2] * a0 - fw[k, 0] * a2)
        uf2 = fv[k, 2] + (fw[k, 0] * a1 - fw[k, 1] * a0)
        rv0 = us0 - uf0
        rv1 = us1 - uf1
        rv2 = us2 - uf2
        rvn = rv0 * n0 + rv1 * n1 + rv2 * n2
        vs0 = rv0 - rvn * n0
        vs1 = rv1 - rvn * n1
        vs2 = rv2 - rvn * n2
        # normal: Hertz kno pd^1.5 less the viscous part, clipped when it would attract
        sq = math.sqrt(pd)
        kn = 1.5 * kno[p] * sq
        ks = kso[p] * sq
        m = mass[s]  # the facet is fixed: m* is the sphere's mass
        cn = 2.0 * math.sqrt(m * kn) * betan
        cs = 2.0 * math.sqrt(m * ks) * betas
        q0, q1, q2, fhm, fpos, fapp = normal_force(kno[p] * pd**1.5, cn, rvn, n0, n1, n2, clip)
        if law == WALL_LAW_LINEAR:
            fcoh = coh[p] * pd
        elif law == WALL_LAW_DISC:
            d = r - pd
            fcoh = coh[p] * (math.pi * (r * r - d * d))
        else:
            fcoh = 0.0
        # shear history: turned with the normal, then twisted by (dt/2)(w_f + w_s).n
        if live[p]:
            e0 = shear[p, 0]
            e1 = shear[p, 1]
            e2 = shear[p, 2]
            m0 = normal[p, 0]
            m1 = normal[p, 1]
            m2 = normal[p, 2]
            ang = dt * 0.5 * (m0 * (fw[k, 0] + w[s, 0]) + m1 * (fw[k, 1] + w[s, 1])
                              + m2 * (fw[k, 2] + w[s, 2]))  # fmt: skip
            e0, e1, e2 = rotate_history(e0, e1, e2, m0, m1, m2, n0, n1, n2, ang)
        else:
            e0 = 0.0
            e1 = 0.0
            e2 = 0.0
        if cap_kind == CAP_REDUCED:
            cap = mu * abs(fapp - fcoh)
        else:
            cap = mu * fpos
        e0, e1, e2, s0, s1, s2, out[p, 4] = shear_step(
            e0, e1, e2, vs0, vs1, vs2, ks, cs, cap, dt, fresh)
        shear[p, 0] = e0
        shear[p, 1] = e1
        shear[p, 2] = e2
        normal[p, 0] = n0
        normal[p, 1] = n1
        normal[p, 2] = n2
        live[p] = True
        out[p, 0] = fhm
        out[p, 1] = fcoh
        out[p, 2] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        out[p, 3] = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        out[p, 5] = fpos
        # the force on the facet (body 1): -(normal force - cohesion) - shear force
        g0 = -(q0 - fcoh * n0) - s0
        g1 = -(q1 - fcoh * n1) - s1
        g2 = -(q2 - fcoh * n2) - s2
        ff[k, 0] += g0
        ff[k, 1] += g1
        ff[k, 2] += g2
        ft[k, 0] += a1 * g2 - a2 * g1
        ft[k, 1] += a2 * g0 - a0 * g2
        ft[k, 2] += a0 * g1 - a1 * g0
        f[s, 0] -= g0
        f[s, 1] -= g1
        f[s, 2] -= g2
        t[s, 0] -= b1 * g2 - b2 * g1
        t[s, 1] -= b2 * g0 - b0 * g2
        t[s, 2] -= b0 * g1 - b1 * g0
    return touching
