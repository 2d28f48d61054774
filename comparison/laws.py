"""The area-based cohesion laws, defined once.

This module is the single definition of every contact law the framework runs:
it is used by the YADE force callback (inside ``yade``, so it imports only
numpy and the standard library), by the LIGGGHTS mapping and by the tests that
check both simulators. Every function works on scalars and on numpy arrays.

Conventions (SI units): ``d`` centre distance [m], ``delta`` normal overlap
[m] (``r1 + r2 - d`` between spheres, ``r - d`` against a wall at distance
``d``), ``k`` cohesion energy density [J/m³]. Forces are magnitudes; a
cohesion force is attractive, a Hertz force repulsive.

The laws (paper: Ramírez-Aragón et al., Materials 11:2341, 2018):

``none``
    plain Hertz–Mindlin, no cohesion.
``sjkr``
    LIGGGHTS ``cohesion sjkr``: F = k·A with A the exact intersection disc of
    two spheres (paper Eq. 13); against a wall A = π(r² − d²).
``sjkr2``
    LIGGGHTS 3.8.0 ``cohesion sjkr2`` as its code computes it: A = 4πR*δ
    between spheres, which is *twice* the paper's Eq. 14 (2πR*δ); against a
    wall LIGGGHTS uses A = 2π r δ.
``sjkr2_paper``
    Eq. 14 as printed: A = 2πR*δ (wall: π r δ). In LIGGGHTS this is ``sjkr2``
    with half the cohesion energy density.
``linear``
    EDEM's linear cohesion (V1): F = k·A along the normal. EDEM documents V1
    only as "F = k A"; its V2 documentation writes the contact area of V1 as
    the one LIGGGHTS's sjkr2 computes, A = 4πR*δ, which we adopt (a documented
    choice: :data:`LINEAR_AREA_FACTOR`). Against a wall (off by default) we use
    LIGGGHTS's sjkr2 wall area 2π r δ so that the law maps onto LIGGGHTS exactly.
    The Coulomb cap sees the Hertz–Mindlin force only (paper Eq. 7).

Friction-cap semantics (:data:`CAP_NAMES`):

``hertz``
    cap = μ |F_n,HM| with F_n,HM the Hertz–Mindlin normal force including
    damping (LIGGGHTS 3.8 default ``tangential_reduce off``; EDEM).
``hertz_minus_cohesion``
    the cohesion force is added into the normal force before the cap:
    cap = μ |F_n,HM − F_coh| (LIGGGHTS 3.3.1, which the 2018 study used, and
    LIGGGHTS 3.8 with ``tangential_reduce on``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, get_args

import numpy as np

#: The law and friction-cap names, as types for the schemas and as tuples.
LawName = Literal["none", "sjkr", "sjkr2", "sjkr2_paper", "linear"]
CapName = Literal["hertz", "hertz_minus_cohesion"]
LAW_NAMES: tuple[str, ...] = get_args(LawName)
CAP_NAMES: tuple[str, ...] = get_args(CapName)

#: Default friction cap per law, following the 2018 study: the LIGGGHTS laws as
#: LIGGGHTS 3.3.1 computed them, linear cohesion as EDEM.
DEFAULT_CAP: dict[str, str] = {
    "none": "hertz",
    "sjkr": "hertz_minus_cohesion",
    "sjkr2": "hertz_minus_cohesion",
    "sjkr2_paper": "hertz_minus_cohesion",
    "linear": "hertz",
}

#: A = factor·π·R*·δ between spheres for the laws with an overlap-linear area.
AREA_FACTOR: dict[str, float] = {"sjkr2": 4.0, "sjkr2_paper": 2.0, "linear": 4.0}
#: A = factor·π·r·δ against a wall for the same laws.
WALL_AREA_FACTOR: dict[str, float] = {"sjkr2": 2.0, "sjkr2_paper": 1.0, "linear": 2.0}
#: The documented choice for EDEM's linear cohesion V1 area (see module doc).
LINEAR_AREA_FACTOR = AREA_FACTOR["linear"]


def check_law(law: str) -> str:
    """Return ``law`` or raise ValueError naming the allowed laws."""
    if law not in LAW_NAMES:
        raise ValueError(f"unknown law {law!r}; allowed: {', '.join(LAW_NAMES)}")
    return law


def resolve_cap(law: str, cap: str | None) -> str:
    """The friction cap for ``law``: ``cap`` if given, else :data:`DEFAULT_CAP`."""
    check_law(law)
    if cap is None:
        return DEFAULT_CAP[law]
    if cap not in CAP_NAMES:
        raise ValueError(f"unknown friction cap {cap!r}; allowed: {', '.join(CAP_NAMES)}")
    return cap


# ------------------------------------------------------------------ geometry


def equivalent_radius(r1: Any, r2: Any | None = None) -> Any:
    """R* = r1 r2/(r1 + r2); against a wall (``r2`` None) R* = r1 (LIGGGHTS)."""
    if r2 is None:
        return r1
    return r1 * r2 / (r1 + r2)


def equivalent_mass(m1: Any, m2: Any | None = None) -> Any:
    """m* = m1 m2/(m1 + m2); against a fixed wall m* = m1."""
    if m2 is None:
        return m1
    return m1 * m2 / (m1 + m2)


def intersection_disc_area(d: Any, r1: Any, r2: Any) -> Any:
    """Area of the circle where two spheres' surfaces intersect (paper Eq. 13).

    A = π/4 (−d+r1+r2)(d+r1−r2)(d−r1+r2)(d+r1+r2)/d², zero when apart; when
    one sphere lies inside the other the area of the smaller one's great circle.
    """
    d = np.asarray(d, dtype=float)
    r1 = np.asarray(r1, dtype=float)
    r2 = np.asarray(r2, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (
            math.pi / 4.0 * (-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)
            / (d * d)
        )
    inside = d <= np.abs(r1 - r2)
    a = np.where(inside, math.pi * np.minimum(r1, r2) ** 2, a)
    a = np.where(d >= r1 + r2, 0.0, a)
    return _like(a)


def cohesion_area(law: str, delta: Any, r1: Any, r2: Any | None = None) -> Any:
    """Contact area A of ``law`` for overlap ``delta``; ``r2`` None means a wall.

    Zero where ``delta <= 0``.
    """
    check_law(law)
    delta = np.asarray(delta, dtype=float)
    r1 = np.asarray(r1, dtype=float)
    pos = np.maximum(delta, 0.0)
    if law == "none":
        a = np.zeros_like(pos * r1)
    elif law == "sjkr":
        if r2 is None:
            d = r1 - pos
            a = math.pi * (r1 * r1 - d * d)
        else:
            r2a = np.asarray(r2, dtype=float)
            a = intersection_disc_area(r1 + r2a - pos, r1, r2a)
    elif r2 is None:
        a = WALL_AREA_FACTOR[law] * math.pi * r1 * pos
    else:
        a = AREA_FACTOR[law] * math.pi * equivalent_radius(r1, np.asarray(r2, float)) * pos
    a = np.where(delta > 0.0, a, 0.0)
    return _like(a)


def cohesion_force(law: str, k: float, delta: Any, r1: Any, r2: Any | None = None) -> Any:
    """Attractive cohesion force magnitude F = k·A [N]."""
    return _like(k * np.asarray(cohesion_area(law, delta, r1, r2)))


# ------------------------------------------------------------------ Hertz–Mindlin


def effective_young(e1: float, nu1: float, e2: float | None = None,
                    nu2: float | None = None) -> float:
    """Y* = 1/((1−ν1²)/E1 + (1−ν2²)/E2) (paper Eq. 8; LIGGGHTS; YADE)."""
    if e2 is None or nu2 is None:
        e2, nu2 = e1, nu1
    return 1.0 / ((1.0 - nu1 * nu1) / e1 + (1.0 - nu2 * nu2) / e2)


def effective_shear(e1: float, nu1: float, e2: float | None = None,
                    nu2: float | None = None) -> float:
    """G* = 1/(2(2−ν1)(1+ν1)/E1 + 2(2−ν2)(1+ν2)/E2) (paper Eq. 9 with G = E/2(1+ν))."""
    if e2 is None or nu2 is None:
        e2, nu2 = e1, nu1
    return 1.0 / (2.0 * (2.0 - nu1) * (1.0 + nu1) / e1 + 2.0 * (2.0 - nu2) * (1.0 + nu2) / e2)


def damping_beta(restitution: float) -> float:
    """β = ln e / sqrt(ln² e + π²) (negative), as LIGGGHTS and EDEM."""
    if not 0.0 < restitution <= 1.0:
        raise ValueError(f"restitution must be in (0, 1] (got {restitution!r})")
    le = math.log(restitution)
    return le / math.sqrt(le * le + math.pi * math.pi)


def yade_beta(restitution: float) -> float:
    """YADE MindlinPhys ``betan``/``betas`` giving LIGGGHTS/EDEM damping.

    YADE's damping is c = 2 β sqrt(m* k) with k = 2 E* sqrt(R* δ); LIGGGHTS's is
    2 sqrt(5/6) |β_L| sqrt(m* S_n) with the same S_n = 2 Y* sqrt(R* δ), so
    β_YADE = sqrt(5/6)·|ln e|/sqrt(ln² e + π²).
    """
    return math.sqrt(5.0 / 6.0) * abs(damping_beta(restitution))


def hertz_stiffness(ystar: float, rstar: Any, delta: Any) -> tuple[Any, Any]:
    """(S_n, k_n): S_n = 2 Y* sqrt(R* δ), k_n = 4/3 Y* sqrt(R* δ) (LIGGGHTS)."""
    sq = np.sqrt(np.asarray(rstar, float) * np.maximum(np.asarray(delta, float), 0.0))
    return _like(2.0 * ystar * sq), _like(4.0 / 3.0 * ystar * sq)


def hertz_normal_force(
    delta: Any,
    vn: Any,
    ystar: float,
    rstar: Any,
    mstar: Any,
    restitution: float,
    *,
    clip: bool = False,
) -> Any:
    """Hertz normal force with LIGGGHTS's damping, positive when repulsive.

    F = k_n δ − γ_n v_n with γ_n = −2 sqrt(5/6) β sqrt(S_n m*), ``vn`` the
    normal approach velocity (positive when closing). LIGGGHTS 3.8 does not clip
    (``limitForce off``); YADE clips to >= 0 (``clip=True``).
    """
    sn, kn = hertz_stiffness(ystar, rstar, delta)
    gamma = -2.0 * math.sqrt(5.0 / 6.0) * damping_beta(restitution) * np.sqrt(
        np.asarray(sn) * np.asarray(mstar, float)
    )
    f = np.asarray(kn) * np.maximum(np.asarray(delta, float), 0.0) + gamma * np.asarray(vn, float)
    if clip:
        f = np.maximum(f, 0.0)
    f = np.where(np.asarray(delta) > 0.0, f, 0.0)
    return _like(f)


def coulomb_cap(mu: float, f_hertz: Any, f_coh: Any, cap: str) -> Any:
    """Maximum tangential force magnitude for a friction-cap semantics.

    ``f_hertz`` is the Hertz–Mindlin normal force including damping (positive
    repulsive), ``f_coh`` the cohesion force magnitude (attractive).
    """
    if cap == "hertz":
        return _like(mu * np.abs(np.asarray(f_hertz, float)))
    if cap == "hertz_minus_cohesion":
        return _like(mu * np.abs(np.asarray(f_hertz, float) - np.asarray(f_coh, float)))
    raise ValueError(f"unknown friction cap {cap!r}; allowed: {', '.join(CAP_NAMES)}")


# ------------------------------------------------------------------ analytic checks


@dataclass(frozen=True)
class HertzImpact:
    """Analytic elastic (e = 1) head-on Hertz impact."""

    max_overlap: float
    peak_force: float
    contact_time: float


def hertz_impact(ystar: float, rstar: float, mstar: float, v_rel: float) -> HertzImpact:
    """Max overlap, peak force and duration of an undamped Hertz collision.

    δ_max = (15 m* v²/(16 Y* sqrt(R*)))^(2/5), F_max = 4/3 Y* sqrt(R*) δ_max^(3/2),
    t_c = 2 c δ_max/v with c = ∫₀¹ (1 − x^(5/2))^(−1/2) dx = (2/5) B(2/5, 1/2) ≈ 1.47164
    (Johnson, Contact Mechanics, §11.4).
    """
    dmax = (15.0 * mstar * v_rel * v_rel / (16.0 * ystar * math.sqrt(rstar))) ** 0.4
    fmax = 4.0 / 3.0 * ystar * math.sqrt(rstar) * dmax**1.5
    c = 0.4 * math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9)
    tc = 2.0 * c * dmax / v_rel
    return HertzImpact(dmax, fmax, tc)


def equilibrium_overlap(
    law: str, k: float, ystar: float, r1: float, r2: float | None = None
) -> float:
    """Overlap at which Hertz repulsion balances the law's cohesion (at rest, no gravity).

    Solves 4/3 Y* sqrt(R*) δ^(3/2) = k A(δ). For the overlap-linear laws this is
    closed form, δ = (3 c π k sqrt(R*)/(4 Y*))² with A = c π R* δ (or c π r δ
    against a wall); for ``sjkr`` it is found numerically. Returns 0 for ``none``.
    """
    check_law(law)
    if law == "none" or k == 0.0:
        return 0.0
    rstar = equivalent_radius(r1, r2)
    if law != "sjkr":
        if r2 is None:
            coeff = WALL_AREA_FACTOR[law] * math.pi * r1
        else:
            coeff = AREA_FACTOR[law] * math.pi * rstar
        # 4/3 Y* sqrt(R*) δ^1.5 = k coeff δ  ->  sqrt(δ) = 3 k coeff / (4 Y* sqrt(R*))
        return (3.0 * k * coeff / (4.0 * ystar * math.sqrt(rstar))) ** 2

    def residual(delta: float) -> float:
        return 4.0 / 3.0 * ystar * math.sqrt(rstar) * delta**1.5 - float(
            cohesion_force(law, k, delta, r1, r2)
        )

    lo, hi = 1e-30, min(r1, r2 if r2 is not None else r1)
    # residual < 0 for small overlaps (A ~ 2πR*δ grows faster than δ^1.5) and > 0 at hi
    if residual(hi) <= 0.0:
        raise ValueError("cohesion too strong: no equilibrium below one radius of overlap")
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if residual(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return math.sqrt(lo * hi)


# ------------------------------------------------------------------ LIGGGHTS mapping


@dataclass(frozen=True)
class LiggghtsCohesion:
    """How a law is written in LIGGGHTS 3.8.0's ``pair_style gran``.

    ``model`` is None (no cohesion keyword), ``"sjkr"`` or ``"sjkr2"``;
    ``energy_density`` is the value for ``cohesionEnergyDensity``.
    """

    model: str | None
    tangential_reduce: bool
    energy_density: float


def liggghts_cohesion(law: str, cap: str | None, k: float) -> LiggghtsCohesion:
    """Map ``law`` with friction cap ``cap`` and energy density ``k`` onto LIGGGHTS."""
    cap = resolve_cap(law, cap)
    reduce = cap == "hertz_minus_cohesion"
    if law == "none":
        return LiggghtsCohesion(None, False, 0.0)
    if law == "sjkr":
        return LiggghtsCohesion("sjkr", reduce, k)
    # sjkr2, linear: A = 4πR*δ = LIGGGHTS sjkr2; sjkr2_paper: half of it.
    factor = AREA_FACTOR[law] / AREA_FACTOR["sjkr2"]
    return LiggghtsCohesion("sjkr2", reduce, k * factor)


def _like(a: Any) -> Any:
    """Return a Python float for 0-d results, the array otherwise."""
    arr = np.asarray(a)
    return float(arr) if arr.ndim == 0 else arr


# ---------------------------------------------------------------- timestep bound


def rayleigh_time(radius: float, density: float, shear_modulus: float, poisson: float) -> float:
    """Rayleigh time of paper Eq. (1): π R / (0.163 ν + 0.8766) · sqrt(ρ / G)."""
    return math.pi * radius / (0.163 * poisson + 0.8766) * math.sqrt(density / shear_modulus)


def rayleigh_time_strict(radii: Any, material_names: Iterable[str],
                         materials: Mapping[str, Any]) -> float:
    """The smallest Rayleigh time over every class radius and mixture material.

    This is the bound LIGGGHTS's ``fix check/timestep/gran`` applies; a timestep
    above it is rejected. ``materials``: name -> an object with ``density``,
    ``shear_modulus`` and ``poisson`` (:class:`comparison.config.sections.Material`).
    """
    r = float(min(radii))
    return min(
        rayleigh_time(r, materials[n].density, materials[n].shear_modulus, materials[n].poisson)
        for n in material_names
    )
