"""Pure tests of comparison/laws.py: every formula against an independent computation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from analytic import impact

from comparison import laws

COHESIVE = ("sjkr", "sjkr2", "sjkr2_paper", "linear")


def cap_disc_area(d, r1, r2):
    """Intersection circle of two spheres from sphere-cap geometry: a² = r1² − x².

    x is the distance from centre 1 to the plane of the intersection circle,
    x = (d² + r1² − r2²)/(2d) (the radical plane).
    """
    x = (d * d + r1 * r1 - r2 * r2) / (2.0 * d)
    return math.pi * (r1 * r1 - x * x)


# ------------------------------------------------------------------ areas


@pytest.mark.parametrize(
    "r1, r2, frac", [(1.0, 1.0, 0.01), (1.0, 1.0, 0.3), (1.0, 0.5, 0.1), (2e-3, 0.6e-3, 0.05)]
)
def test_eq13_matches_sphere_cap_geometry(r1, r2, frac):
    d = (r1 + r2) * (1.0 - frac)
    assert d > abs(r1 - r2)
    expected = cap_disc_area(d, r1, r2)
    assert laws.intersection_disc_area(d, r1, r2) == pytest.approx(expected, rel=1e-12)
    # the same circle seen from sphere 2
    assert cap_disc_area(d, r2, r1) == pytest.approx(expected, rel=1e-9)
    # through the law, with the overlap as input
    delta = r1 + r2 - d
    assert laws.cohesion_area("sjkr", delta, r1, r2) == pytest.approx(expected, rel=1e-12)


def test_eq13_limits_and_arrays():
    r1, r2 = 1.0, 0.4
    assert laws.intersection_disc_area(1.5, r1, r2) == 0.0  # apart
    assert laws.intersection_disc_area(1.4, r1, r2) == pytest.approx(0.0, abs=1e-15)  # touching
    # sphere 2 inside sphere 1: the smaller great circle
    assert laws.intersection_disc_area(0.5, r1, r2) == pytest.approx(math.pi * r2**2)
    d = np.linspace(0.7, 1.3, 7)
    got = laws.intersection_disc_area(d, r1, r2)
    assert np.allclose(got, [cap_disc_area(x, r1, r2) for x in d], rtol=1e-12)
    assert np.all(np.asarray(laws.cohesion_area("sjkr", [-1e-6, 0.0], r1, r2)) == 0.0)


@pytest.mark.parametrize("r1, r2", [(1e-3, 1e-3), (1.5e-3, 0.6e-3)])
def test_sjkr2_is_twice_paper_eq14(r1, r2):
    rstar = r1 * r2 / (r1 + r2)
    for delta in (1e-7, 1e-5, 2e-4):
        eq14 = 2.0 * math.pi * delta * rstar  # the paper's Eq. 14 as printed
        assert laws.cohesion_area("sjkr2_paper", delta, r1, r2) == pytest.approx(eq14, rel=1e-14)
        assert laws.cohesion_area("sjkr2", delta, r1, r2) == pytest.approx(2 * eq14, rel=1e-14)
        assert laws.cohesion_area("linear", delta, r1, r2) == pytest.approx(2 * eq14, rel=1e-14)
        assert laws.cohesion_force("sjkr2", 3e6, delta, r1, r2) == pytest.approx(
            3e6 * 2 * eq14, rel=1e-14
        )


def test_sjkr_tends_to_paper_eq14_for_equal_spheres():
    """Equal spheres: Eq. 13 gives π(rδ − δ²/4), Eq. 14 π r δ; ratio 1 − δ/(4r)."""
    r = 1.05e-3
    for frac in (1e-6, 1e-4, 1e-2):
        delta = frac * r
        ratio = laws.cohesion_area("sjkr", delta, r, r) / laws.cohesion_area(
            "sjkr2_paper", delta, r, r
        )
        assert ratio == pytest.approx(1.0 - frac / 4.0, rel=1e-9)
        assert ratio < 1.0  # the paper: sjkr's area is slightly lower


def test_wall_areas():
    r = 1e-3
    for delta in (1e-7, 1e-5):
        d = r - delta
        assert laws.cohesion_area("sjkr", delta, r) == pytest.approx(math.pi * (r * r - d * d))
        assert laws.cohesion_area("sjkr2", delta, r) == pytest.approx(2 * math.pi * r * delta)
        assert laws.cohesion_area("sjkr2_paper", delta, r) == pytest.approx(math.pi * r * delta)
        assert laws.cohesion_area("linear", delta, r) == pytest.approx(2 * math.pi * r * delta)
    for law in laws.LAW_NAMES:
        assert laws.cohesion_area(law, 0.0, r) == 0.0
        assert laws.cohesion_area(law, -1e-6, r, r) == 0.0
    assert laws.cohesion_area("none", 1e-5, r, r) == 0.0


def test_unknown_law_and_cap():
    with pytest.raises(ValueError, match="unknown law"):
        laws.cohesion_area("jkr", 1e-6, 1e-3)
    with pytest.raises(ValueError, match="unknown friction cap"):
        laws.resolve_cap("sjkr", "tangential")
    with pytest.raises(ValueError, match="unknown friction cap"):
        laws.coulomb_cap(0.5, 1.0, 0.2, "reduced")


# ------------------------------------------------------------------ caps


def test_coulomb_caps():
    assert laws.coulomb_cap(0.5, 10.0, 4.0, "hertz") == 5.0
    assert laws.coulomb_cap(0.5, 10.0, 4.0, "hertz_minus_cohesion") == 3.0
    # cohesion stronger than the Hertz force: the magnitude of the net normal force
    assert laws.coulomb_cap(0.5, 1.0, 4.0, "hertz_minus_cohesion") == 1.5
    # negative (viscous) Hertz–Mindlin force, as LIGGGHTS 3.8 lets it be
    assert laws.coulomb_cap(0.5, -2.0, 0.0, "hertz") == 1.0
    got = laws.coulomb_cap(0.3, np.array([1.0, 2.0]), np.array([0.5, 0.0]), "hertz_minus_cohesion")
    assert np.allclose(got, [0.15, 0.6])


def test_default_caps():
    assert laws.resolve_cap("sjkr", None) == "hertz_minus_cohesion"
    assert laws.resolve_cap("sjkr2", None) == "hertz_minus_cohesion"
    assert laws.resolve_cap("sjkr2_paper", None) == "hertz_minus_cohesion"
    assert laws.resolve_cap("linear", None) == "hertz"
    assert laws.resolve_cap("none", None) == "hertz"
    assert laws.resolve_cap("linear", "hertz_minus_cohesion") == "hertz_minus_cohesion"


# ------------------------------------------------------------------ Hertz–Mindlin


def test_damping_beta_values():
    for e in (0.2, 0.5):
        le = math.log(e)
        assert laws.damping_beta(e) == pytest.approx(le / math.sqrt(le * le + math.pi**2))
    assert laws.damping_beta(0.2) == pytest.approx(-0.45594981, rel=1e-7)
    assert laws.damping_beta(0.5) == pytest.approx(-0.21545376, rel=1e-7)
    assert laws.damping_beta(1.0) == 0.0
    for bad in (0.0, -0.1, 1.01):
        with pytest.raises(ValueError):
            laws.damping_beta(bad)


def test_yade_beta_gives_liggghts_damping():
    """YADE cn = 2 β_Y sqrt(m* k) with k = 2E* sqrt(R*δ) equals LIGGGHTS's γn."""
    ystar, rstar, mstar, delta = 1.3e8, 5e-4, 1e-5, 2e-6
    for e in (0.2, 0.5, 0.9, 1.0):
        b = laws.yade_beta(e)
        assert b == pytest.approx(math.sqrt(5.0 / 6.0) * abs(laws.damping_beta(e)))
        cn_yade = 2.0 * b * math.sqrt(mstar * 2.0 * ystar * math.sqrt(rstar * delta))
        sn, _ = laws.hertz_stiffness(ystar, rstar, delta)
        gamma_liggghts = -2.0 * math.sqrt(5.0 / 6.0) * laws.damping_beta(e) * math.sqrt(sn * mstar)
        assert cn_yade == pytest.approx(gamma_liggghts, rel=1e-12)
    assert laws.yade_beta(0.2) == pytest.approx(0.41622333, rel=1e-7)
    assert laws.yade_beta(0.5) == pytest.approx(0.19668148, rel=1e-7)


def test_effective_moduli():
    assert laws.effective_young(2e8, 0.25) == pytest.approx(2e8 / (2 * (1 - 0.0625)))
    e_mix = laws.effective_young(4.8e10, 0.25, 2e11, 0.3)
    assert e_mix == pytest.approx(1 / ((1 - 0.0625) / 4.8e10 + (1 - 0.09) / 2e11))
    g1, g2 = 4.8e10 / 2.5, 2e11 / 2.6  # G = E / 2(1+ν)
    g_mix = laws.effective_shear(4.8e10, 0.25, 2e11, 0.3)
    assert g_mix == pytest.approx(1 / ((2 - 0.25) / g1 + (2 - 0.3) / g2))  # paper Eq. 9
    assert laws.equivalent_radius(1.0, 1.0) == 0.5
    assert laws.equivalent_radius(1.0) == 1.0
    assert laws.equivalent_mass(2.0, 2.0) == 1.0
    assert laws.equivalent_mass(2.0) == 2.0


def test_hertz_normal_force_clipping():
    args = dict(ystar=1e8, rstar=1e-3, mstar=1e-5, restitution=0.5)
    # separating fast at a small overlap: the viscous term wins
    f = laws.hertz_normal_force(1e-8, -1.0, **args)
    assert f < 0.0
    assert laws.hertz_normal_force(1e-8, -1.0, clip=True, **args) == 0.0
    assert laws.hertz_normal_force(0.0, 1.0, **args) == 0.0
    assert laws.hertz_normal_force(-1e-6, 1.0, **args) == 0.0
    elastic = laws.hertz_normal_force(1e-6, 0.0, **args)
    assert elastic == pytest.approx(4 / 3 * 1e8 * math.sqrt(1e-3) * 1e-6**1.5)


def test_hertz_impact_matches_ode():
    ystar, rstar, mstar, v = laws.effective_young(4.8e10, 0.25), 5e-3, 5.2e-3, 10.0
    ana = laws.hertz_impact(ystar, rstar, mstar, v)
    tc, dmax, fmax, vout = impact(ystar, rstar, mstar, v, 1.0, False)
    assert ana.max_overlap == pytest.approx(dmax, rel=1e-6)
    assert ana.peak_force == pytest.approx(fmax, rel=1e-6)
    assert ana.contact_time == pytest.approx(tc, rel=1e-4)  # 2.8683: 5 significant digits
    assert vout == pytest.approx(v, rel=1e-8)


@pytest.mark.parametrize("e", [0.2, 0.5, 0.9])
def test_liggghts_damping_gives_the_restitution(e):
    """Unclipped (LIGGGHTS) Hertz damping reproduces e exactly; YADE's clipping raises it."""
    ystar, rstar, mstar, v = 1.3e8, 5e-4, 1e-5, 0.5
    *_, vout = impact(ystar, rstar, mstar, v, e, False)
    assert vout / v == pytest.approx(e, rel=1e-6)
    *_, vout_clipped = impact(ystar, rstar, mstar, v, e, True)
    assert vout_clipped / v > e + 0.001


# ------------------------------------------------------------------ equilibrium


@pytest.mark.parametrize("law", COHESIVE)
@pytest.mark.parametrize("wall", [False, True])
def test_equilibrium_overlap_residual(law, wall):
    ystar = laws.effective_young(2.5e8, 0.25)
    r = 1.05e-3
    r2 = None if wall else 0.8e-3
    k = 3e6
    delta = laws.equilibrium_overlap(law, k, ystar, r, r2)
    assert 0.0 < delta < 0.2 * r
    rstar = laws.equivalent_radius(r, r2)
    hertz = 4.0 / 3.0 * ystar * math.sqrt(rstar) * delta**1.5
    coh = laws.cohesion_force(law, k, delta, r, r2)
    assert hertz == pytest.approx(coh, rel=1e-9)
    # stable: attraction wins below, repulsion above
    for s, sign in ((0.9, -1.0), (1.1, 1.0)):
        d = s * delta
        net = 4.0 / 3.0 * ystar * math.sqrt(rstar) * d**1.5 - laws.cohesion_force(law, k, d, r, r2)
        assert sign * net > 0.0


def test_equilibrium_overlap_example_and_none():
    ystar = laws.effective_young(2.5e8, 0.25)
    # configs/contact/cohesive_pair_at_rest.yaml quotes 23.6 um
    delta = laws.equilibrium_overlap("sjkr2", 3e6, ystar, 1.05e-3, 1.05e-3)
    assert delta == pytest.approx(23.6e-6, rel=2e-3)
    # sjkr2 has twice the area of sjkr2_paper: (2)^2 = 4 times the overlap
    paper = laws.equilibrium_overlap("sjkr2_paper", 3e6, ystar, 1.05e-3, 1.05e-3)
    assert delta / paper == pytest.approx(4.0, rel=1e-12)
    assert laws.equilibrium_overlap("none", 3e6, ystar, 1e-3, 1e-3) == 0.0
    assert laws.equilibrium_overlap("sjkr", 0.0, ystar, 1e-3, 1e-3) == 0.0


# ------------------------------------------------------------------ LIGGGHTS mapping


def test_liggghts_mapping():
    k = 3e6
    m = laws.liggghts_cohesion("sjkr2_paper", None, k)
    assert (m.model, m.energy_density, m.tangential_reduce) == ("sjkr2", k / 2, True)
    m = laws.liggghts_cohesion("linear", None, k)
    assert (m.model, m.energy_density, m.tangential_reduce) == ("sjkr2", k, False)
    m = laws.liggghts_cohesion("sjkr", None, k)
    assert (m.model, m.energy_density, m.tangential_reduce) == ("sjkr", k, True)
    m = laws.liggghts_cohesion("sjkr2", None, k)
    assert (m.model, m.energy_density, m.tangential_reduce) == ("sjkr2", k, True)
    m = laws.liggghts_cohesion("sjkr2", "hertz", k)
    assert m.tangential_reduce is False
    m = laws.liggghts_cohesion("linear", "hertz_minus_cohesion", k)
    assert m.tangential_reduce is True
    m = laws.liggghts_cohesion("none", None, k)
    assert m.model is None and m.energy_density == 0.0


@pytest.mark.parametrize("law", COHESIVE)
def test_liggghts_mapping_reproduces_the_force(law):
    """LIGGGHTS's own area with the mapped k gives this law's force."""
    r1, r2, delta, k = 1e-3, 0.7e-3, 3e-6, 3e6
    m = laws.liggghts_cohesion(law, None, k)
    liggghts_force = laws.cohesion_force(m.model, m.energy_density, delta, r1, r2)
    assert liggghts_force == pytest.approx(laws.cohesion_force(law, k, delta, r1, r2), rel=1e-14)
