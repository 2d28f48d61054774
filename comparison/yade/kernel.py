"""The compiled per-contact pass of the cohesion callback: every sphere–sphere contact.

One function, :func:`pair_forces`, takes the callback's own arrays — sphere centres,
velocities and spins, the Verlet pairs with their constants and their shear history —
and returns the force and torque on every sphere from every sphere–sphere contact:
YADE 2023.02a's Hertz–Mindlin (``Ig2_Sphere_Sphere_ScGeom(avoidGranularRatcheting=
False)``, ``Ip2_FrictMat_FrictMat_MindlinPhys``, ``Law2_ScGeom_MindlinPhys_Mindlin``)
with the cohesion law, the optional unclipped normal force, the friction cap and the
shear history rule of the run. YADE itself computes no sphere–sphere contact (its
collider never pairs two spheres), so nothing crosses into YADE per contact: the
callback reads the bodies once and adds one force and one torque per body.

The arithmetic follows YADE's order of operations, so that a step from the same state
gives YADE's forces to rounding (``docs/yade-cohesion.md``, "The compiled pass").
Compiled with numba where it imports, by the decorator and cache of the mesh walls'
kernels (:func:`comparison.yade.wall_kernels.compiled`); without numba the same
functions run as plain Python (:data:`COMPILED` is False), tested to give the same
numbers, and :func:`require_compiled` says how to install it.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from comparison.yade.wall_kernels import NUMBA, compiled

#: Whether the kernels are compiled (numba imported).
COMPILED = NUMBA

#: How to get numba, for the error and warning messages.
INSTALL_HINT = (
    "install numba: inside yade `apt-get install python3-numba` (Debian), in the "
    "virtualenv `pip install numba` (`make install` does the first, `make test` both)"
)

#: Law codes of :func:`pair_forces`: no cohesion, SJKR's intersection disc, or an area
#: linear in the overlap (sjkr2, sjkr2_paper, linear: F = slope * delta).
LAW_NONE, LAW_DISC, LAW_LINEAR = 0, 1, 2
#: Friction caps: mu |F_n| or mu |F_n - F_coh| (LIGGGHTS ``tangential_reduce``).
CAP_HERTZ, CAP_REDUCED = 0, 1
#: Shear history rules: YADE's sum of increments at each step's stiffness, or
#: LIGGGHTS's stored displacement times the current stiffness (the secant rule).
HISTORY_INCREMENTAL, HISTORY_SECANT = 0, 1


def require_compiled(where: str) -> None:
    """Warn (once per call site) that the kernels run as plain Python: slow, same numbers."""
    if not COMPILED:
        warnings.warn(
            f"{where}: numba is not importable, the contact kernels run as plain Python "
            f"(the same forces, 50-200x slower); {INSTALL_HINT}",
            RuntimeWarning,
            stacklevel=2,
        )


@compiled
def normal_force(
    fel: float, cn: float, rvn: float, n0: float, n1: float, n2: float, clip: bool
) -> tuple[float, float, float, float, float, float]:
    """Law2_ScGeom_MindlinPhys_Mindlin's normal force: the elastic ``fel`` along n less the
    viscous cn (n·v) n. Returns the force vector applied (zero where it would attract and
    ``clip``), F_HM (positive repulsive, unclipped), YADE's clipped |normalForce| and the
    F_HM applied."""
    q0 = fel * n0 - cn * (rvn * n0)
    q1 = fel * n1 - cn * (rvn * n1)
    q2 = fel * n2 - cn * (rvn * n2)
    fhm = q0 * n0 + q1 * n1 + q2 * n2
    if fhm < 0.0:
        if clip:
            return 0.0, 0.0, 0.0, fhm, 0.0, 0.0
        return q0, q1, q2, fhm, 0.0, fhm
    return q0, q1, q2, fhm, math.sqrt(q0 * q0 + q1 * q1 + q2 * q2), fhm


@compiled
def rotate_history(
    e0: float, e1: float, e2: float, m0: float, m1: float, m2: float,
    n0: float, n1: float, n2: float, ang: float,
) -> tuple[float, float, float]:
    """The last step's elastic shear force turned into this step's tangent plane, as
    ``ScGeom::rotate``: by the normal's turn (old normal ``m`` × new ``n``), then by the
    twist ``ang`` = dt/2 (ω1 + ω2)·m about the old normal."""
    o0 = m1 * n2 - m2 * n1
    o1 = m2 * n0 - m0 * n2
    o2 = m0 * n1 - m1 * n0
    t0 = ang * m0
    t1 = ang * m1
    t2 = ang * m2
    c0 = e1 * o2 - e2 * o1
    c1 = e2 * o0 - e0 * o2
    c2 = e0 * o1 - e1 * o0
    e0 -= c0
    e1 -= c1
    e2 -= c2
    c0 = e1 * t2 - e2 * t1
    c1 = e2 * t0 - e0 * t2
    c2 = e0 * t1 - e1 * t0
    return e0 - c0, e1 - c1, e2 - c2


@compiled
def shear_step(
    e0: float, e1: float, e2: float, vs0: float, vs1: float, vs2: float,
    ks: float, cs: float, cap: float, dt: float, fresh: bool,
) -> tuple[float, float, float, float, float, float, float]:
    """The shear increment and Mohr–Coulomb of one contact, as Law2_ScGeom_MindlinPhys_Mindlin.

    ``e`` the elastic force so far, ``vs`` the tangential relative velocity (it goes
    through Ig2's shearInc = dt v_s and back, as YADE's does). The elastic force is
    checked against ``cap``: above it, rescaled to it and no damping; else the damping
    −cs v_s is added. Returns the new elastic force, the shear force and 1.0 where the
    contact slides. ``fresh``: no increment this step.
    """
    u0 = vs0 * dt
    u1 = vs1 * dt
    u2 = vs2 * dt
    vs0 = u0 / dt
    vs1 = u1 / dt
    vs2 = u2 / dt
    if fresh:
        e0 = 0.0
        e1 = 0.0
        e2 = 0.0
    else:
        e0 = e0 - ks * (vs0 * dt)
        e1 = e1 - ks * (vs1 * dt)
        e2 = e2 - ks * (vs2 * dt)
    el2 = e0 * e0 + e1 * e1 + e2 * e2
    if el2 > cap * cap:
        ratio = cap / math.sqrt(el2)
        e0 *= ratio
        e1 *= ratio
        e2 *= ratio
        return e0, e1, e2, e0, e1, e2, 1.0
    return e0, e1, e2, e0 - cs * vs0, e1 - cs * vs1, e2 - cs * vs2, 0.0


@compiled
def pair_forces(
    x: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    radius: np.ndarray,
    pi: np.ndarray,
    pj: np.ndarray,
    kno: np.ndarray,
    kso: np.ndarray,
    mstar: np.ndarray,
    coh: np.ndarray,
    law: int,
    betan: float,
    betas: float,
    mu: float,
    cap_kind: int,
    clip: bool,
    history: int,
    ratchet: bool,
    dt: float,
    fresh: bool,
    shear: np.ndarray,
    normal: np.ndarray,
    delta_last: np.ndarray,
    live: np.ndarray,
    f: np.ndarray,
    t: np.ndarray,
    out: np.ndarray,
) -> int:
    """Forces (``f``) and torques (``t``) of every Verlet pair, added to the (n, 3) arrays.

    Per pair ``p`` (i = ``pi[p]`` < j = ``pj[p]``): ``kno`` = 4/3 Y* sqrt(R*), ``kso`` =
    8 G* sqrt(R*), ``mstar`` m*, ``coh`` the cohesion constant (``LAW_LINEAR``: k dA/dδ;
    ``LAW_DISC``: k). The history, in and out: ``shear`` (m, 3) the elastic shear force
    of the last step (YADE's ``shearElastic``), ``normal`` (m, 3) the contact normal
    then, ``delta_last`` the overlap then, ``live`` whether the pair was in contact.
    ``x``, ``v``, ``w`` (n, 3): positions x(n), velocities v(n - 1/2) and spins, as
    YADE's InteractionLoop sees them at step n. ``ratchet``: the shear increment with
    YADE's default ``Ig2_Sphere_Sphere_ScGeom`` kinematics (``avoidGranularRatcheting``:
    the translation part scaled by (r1 + r2)/(r1 + r2 − δ), the spins' levers the full
    radii); off, LIGGGHTS's (levers r − δ/2). ``fresh``: this step makes no shear
    increment (LIGGGHTS's setup force at step 0 does not advance the history). ``out``
    (m, 6) gets per pair (0 where apart): the Hertz + damping normal force (positive
    repulsive, unclipped), the cohesion force, |elastic shear force|, |shear force|,
    1.0 where the contact slides, and YADE's |normalForce| (clipped). Returns the
    number of pairs in contact.
    """
    npairs = pi.shape[0]
    touching = 0
    for p in range(npairs):
        i = pi[p]
        j = pj[p]
        r1 = radius[i]
        r2 = radius[j]
        # Ig2_Sphere_Sphere_ScGeom: normal from i to j, overlap, contact point
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        pd = r1 + r2 - dist
        if not pd > 0.0:
            live[p] = False
            for c in range(6):
                out[p, c] = 0.0
            continue
        touching += 1
        if dist == 0.0:  # concentric: YADE's normal is 0/0
            n0 = n1 = n2 = math.nan
        else:
            n0 = d0 / dist
            n1 = d1 / dist
            n2 = d2 / dist
        lever = r1 - 0.5 * pd
        cp0 = x[i, 0] + lever * n0
        cp1 = x[i, 1] + lever * n1
        cp2 = x[i, 2] + lever * n2
        a0 = cp0 - x[i, 0]  # contact point from each centre
        a1 = cp1 - x[i, 1]
        a2 = cp2 - x[i, 2]
        b0 = cp0 - x[j, 0]
        b1 = cp1 - x[j, 1]
        b2 = cp2 - x[j, 2]
        # relative velocity of j against i at the contact point (lever r - pd/2)
        rv0 = (v[j, 0] + (w[j, 1] * b2 - w[j, 2] * b1)) - (v[i, 0] + (w[i, 1] * a2 - w[i, 2] * a1))
        rv1 = (v[j, 1] + (w[j, 2] * b0 - w[j, 0] * b2)) - (v[i, 1] + (w[i, 2] * a0 - w[i, 0] * a2))
        rv2 = (v[j, 2] + (w[j, 0] * b1 - w[j, 1] * b0)) - (v[i, 2] + (w[i, 0] * a1 - w[i, 1] * a0))
        rvn = rv0 * n0 + rv1 * n1 + rv2 * n2
        if ratchet:  # YADE's default kinematics for the shear increment only
            alpha = (r1 + r2) / (r1 + r2 - pd)
            # w_j x (-r2 n) - w_i x (r1 n)
            k0 = alpha * (v[j, 0] - v[i, 0]) + (-r2) * (w[j, 1] * n2 - w[j, 2] * n1) - r1 * (
                w[i, 1] * n2 - w[i, 2] * n1)
            k1 = alpha * (v[j, 1] - v[i, 1]) + (-r2) * (w[j, 2] * n0 - w[j, 0] * n2) - r1 * (
                w[i, 2] * n0 - w[i, 0] * n2)
            k2 = alpha * (v[j, 2] - v[i, 2]) + (-r2) * (w[j, 0] * n1 - w[j, 1] * n0) - r1 * (
                w[i, 0] * n1 - w[i, 1] * n0)
            kn_ = k0 * n0 + k1 * n1 + k2 * n2
            vs0 = k0 - kn_ * n0
            vs1 = k1 - kn_ * n1
            vs2 = k2 - kn_ * n2
        else:
            vs0 = rv0 - rvn * n0
            vs1 = rv1 - rvn * n1
            vs2 = rv2 - rvn * n2
        # normal (Law2_ScGeom_MindlinPhys_Mindlin): kno pd^1.5 along n, less the viscous
        # force cn (n.v) n; clipped to 0 when it would attract, as YADE, unless ``clip`` off
        sq = math.sqrt(pd)
        kn = 1.5 * kno[p] * sq
        ks = kso[p] * sq
        m = mstar[p]
        cn = 2.0 * math.sqrt(m * kn) * betan
        cs = 2.0 * math.sqrt(m * ks) * betas
        q0, q1, q2, fhm, fpos, fapp = normal_force(kno[p] * pd**1.5, cn, rvn, n0, n1, n2, clip)
        if law == LAW_LINEAR:
            fcoh = coh[p] * pd
        elif law == LAW_DISC:
            dd = dist
            area = (
                math.pi / 4.0 * (-dd + r1 + r2) * (dd + r1 - r2) * (dd - r1 + r2) * (dd + r1 + r2)
                / (dd * dd)
            )
            if dd <= abs(r1 - r2):
                rm = min(r1, r2)
                area = math.pi * rm * rm
            fcoh = coh[p] * area
        else:
            fcoh = 0.0
        # shear history: the last step's elastic force rotated into this step's plane
        # (ScGeom::rotate: the normal's turn, then the twist (dt/2)(w1 + w2).n about it)
        if live[p]:
            e0 = shear[p, 0]
            e1 = shear[p, 1]
            e2 = shear[p, 2]
            if history == HISTORY_SECANT:  # stored displacement x current stiffness
                s = math.sqrt(pd / delta_last[p])
                e0 = e0 * s
                e1 = e1 * s
                e2 = e2 * s
            m0 = normal[p, 0]
            m1 = normal[p, 1]
            m2 = normal[p, 2]
            ang = dt * 0.5 * (m0 * (w[i, 0] + w[j, 0]) + m1 * (w[i, 1] + w[j, 1])
                              + m2 * (w[i, 2] + w[j, 2]))  # fmt: skip
            e0, e1, e2 = rotate_history(e0, e1, e2, m0, m1, m2, n0, n1, n2, ang)
        else:  # a new contact: no history
            e0 = 0.0
            e1 = 0.0
            e2 = 0.0
        # Mohr-Coulomb: the elastic force against the cap; sliding drops the damping.
        # YADE's own rule (incremental history) caps on its clipped |normalForce|; the
        # LIGGGHTS rule on the normal force applied (unclipped unless ``clip``)
        if history == HISTORY_INCREMENTAL:
            if cap_kind == CAP_REDUCED:
                cap = mu * abs(fapp - fcoh) if fpos > 0.0 else 0.0
            else:
                cap = mu * fpos
        elif cap_kind == CAP_REDUCED:
            cap = mu * abs(fapp - fcoh)
        else:
            cap = mu * abs(fapp)
        e0, e1, e2, s0, s1, s2, out[p, 4] = shear_step(
            e0, e1, e2, vs0, vs1, vs2, ks, cs, cap, dt, fresh)
        shear[p, 0] = e0
        shear[p, 1] = e1
        shear[p, 2] = e2
        normal[p, 0] = n0
        normal[p, 1] = n1
        normal[p, 2] = n2
        delta_last[p] = pd
        live[p] = True
        out[p, 0] = fhm
        out[p, 1] = fcoh
        out[p, 2] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        out[p, 3] = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        out[p, 5] = fpos
        # cohesion along the line of centres, attractive: on j towards i
        g0 = -(q0 - fcoh * n0) - s0
        g1 = -(q1 - fcoh * n1) - s1
        g2 = -(q2 - fcoh * n2) - s2
        # applyForceAtContactPoint(-Fn - Fs): i gets F, j gets -F, torques about centres
        f[i, 0] += g0
        f[i, 1] += g1
        f[i, 2] += g2
        f[j, 0] -= g0
        f[j, 1] -= g1
        f[j, 2] -= g2
        t[i, 0] += a1 * g2 - a2 * g1
        t[i, 1] += a2 * g0 - a0 * g2
        t[i, 2] += a0 * g1 - a1 * g0
        t[j, 0] -= b1 * g2 - b2 * g1
        t[j, 1] -= b2 * g0 - b0 * g2
        t[j, 2] -= b0 * g1 - b1 * g0
    return touching


@compiled
def max_step(x: np.ndarray, ref: np.ndarray) -> float:
    """max |x - ref| over every component (the Verlet list's rebuild test)."""
    best = 0.0
    for i in range(x.shape[0]):
        for c in range(3):
            d = abs(x[i, c] - ref[i, c])
            if d > best:
                best = d
    return best
