"""The linearised contact network and its timestep limit (pure: no simulator).

Analytic cases: one sphere pressed onto a punch face has a normal mode and, per
tangential direction, one slide-and-spin mode; both are single damped oscillators
whose explicit-scheme limit is 2 (sqrt(1 + ζ²) − ζ)/ω.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from comparison import laws
from comparison.measure.results import limit as tl

MATERIALS = {"grain": {"young": 2.5e8, "poisson": 0.25, "density": 3500.0},
             "steel": {"young": 2.0e8, "poisson": 0.25, "density": 8000.0}}
INTERACTIONS = {"restitution": 0.2, "cohesion_energy_density": 3.0e6}
R = 1.05e-3


def state(rows: list[tuple[float, float, float, float]]) -> pd.DataFrame:
    return pd.DataFrame([{"id": k + 1, "radius": r, "density": 3500.0, "material": "grain",
                          "x": x, "y": y, "z": z} for k, (r, x, y, z) in enumerate(rows)])


def one_sphere_on_punch(delta: float) -> tuple[tl.Network, dict[str, float]]:
    """A sphere overlapping the lower punch face by ``delta``, nothing else near."""
    net = tl.network(state([(R, 0.0, 0.0, R - delta)]), MATERIALS, "steel", INTERACTIONS,
                     "sjkr2", gap=1.0, die=None)
    m = 3500.0 * 4.0 / 3.0 * math.pi * R**3
    inertia = 0.4 * m * R * R
    ystar = laws.effective_young(2.5e8, 0.25, 2.0e8, 0.25)
    gstar = laws.effective_shear(2.5e8, 0.25, 2.0e8, 0.25)
    sq = math.sqrt(R * delta)
    s_n, s_t = 2.0 * ystar * sq, 8.0 * gstar * sq
    z = math.sqrt(5.0 / 6.0) * abs(laws.damping_beta(0.2))
    lever = R - delta / 2.0
    w_n = math.sqrt(s_n / m)
    w_t = math.sqrt(s_t * (1.0 / m + lever * lever / inertia))
    zeta_t = 2.0 * z * math.sqrt(s_t * m) * w_t / (2.0 * s_t)
    return net, {"w_n": w_n, "zeta_n": z, "w_t": w_t, "zeta_t": zeta_t}


def single_mode_limit(omega: float, zeta: float) -> float:
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / omega


def test_one_sphere_modes_are_the_analytic_oscillators() -> None:
    net, a = one_sphere_on_punch(0.2 * R)
    assert (net.n_spheres, net.n_sphere_contacts, net.n_wall_contacts) == (1, 0, 1)
    found = sorted(tl.modes(net), key=lambda m: m.omega)
    omegas = [m.omega for m in found]
    # the normal mode, then two slide-and-spin modes (x and y) at the same frequency
    assert omegas[0] == pytest.approx(a["w_n"], rel=1e-9)
    assert omegas[1:] == pytest.approx([a["w_t"], a["w_t"]], rel=1e-9)
    assert found[0].damping_ratio == pytest.approx(a["zeta_n"], rel=1e-9)
    assert found[2].damping_ratio == pytest.approx(a["zeta_t"], rel=1e-9)
    # the spin mode is the heavily damped one: ζ = 0.42 sqrt(1 + m l²/I), l = 0.9 r
    assert found[2].damping_ratio > 1.7 * a["zeta_n"]
    assert found[2].rotational_share > 0.5 > found[0].rotational_share == 0.0


def test_limit_of_one_sphere_is_its_most_limiting_mode() -> None:
    net, a = one_sphere_on_punch(0.2 * R)
    expected = min(single_mode_limit(a["w_n"], a["zeta_n"]),
                   single_mode_limit(a["w_t"], a["zeta_t"]))
    limit = tl.timestep_limit(net)
    assert limit is not None
    assert limit.timestep_limit_modal == pytest.approx(expected, rel=1e-9)
    # the bisection of the iterated map finds the same edge, to its precision
    assert limit.timestep_limit == pytest.approx(expected, rel=2.0 * tl.PRECISION)
    assert limit.timestep_limit <= expected * (1.0 + 1e-9)
    # the edge is real: just below it a perturbation dies out, just above it grows
    assert tl.growth_rate(net, 0.97 * expected) < 1e-9  # what is left: rigid rolling
    assert tl.growth_rate(net, 1.03 * expected) > tl.GROWING
    # and damping is what lowers it: the undamped limit 2/ω is far higher
    assert expected < 0.6 * 2.0 / a["w_t"]


def test_pair_normal_stiffness_has_the_cohesion_slope() -> None:
    delta = 0.1 * R
    d = 2.0 * R - delta
    pair = state([(R, 0.0, 0.0, 0.5), (R, d, 0.0, 0.5)])
    plain = tl.network(pair, MATERIALS, "steel", INTERACTIONS, "none", gap=1.0, die=None)
    coh = tl.network(pair, MATERIALS, "steel", INTERACTIONS, "sjkr2", gap=1.0, die=None)
    assert (plain.n_sphere_contacts, plain.n_wall_contacts) == (1, 0)
    ystar = laws.effective_young(2.5e8, 0.25)
    s_n = 2.0 * ystar * math.sqrt(R / 2.0 * delta)
    # x of sphere 1 against x of sphere 2: −k_n (the contact normal is x)
    assert plain.stiffness[0, 6] == pytest.approx(-s_n, rel=1e-9)
    # sjkr2: F = k 4 π R* δ, so dF/dδ = k 4 π R* less normal stiffness
    slope = 3.0e6 * laws.AREA_FACTOR["sjkr2"] * math.pi * R / 2.0
    assert coh.stiffness[0, 6] == pytest.approx(-(s_n - slope), rel=1e-6)
    k = plain.stiffness.toarray()
    assert np.allclose(k, k.T, rtol=0.0, atol=1e-9 * abs(k).max())


def test_walls_punch_faces_and_the_die_side_a_sphere_crosses_most() -> None:
    pos = np.array([[0.0, 0.0, 0.9 * R],  # on the lower punch
                    [0.0, 0.0, 0.02 - 0.8 * R],  # under the upper punch at 0.02
                    [0.011 - 0.9 * R, 0.0, 0.01],  # at the die wall, near a vertex
                    [0.0, 0.0, 0.01]])  # free
    radius = np.full(4, R)
    idx, normal, overlap = tl.wall_contacts(pos, radius, 0.02, (0.011, 74))
    assert sorted(idx.tolist()) == [0, 1, 2]
    by = {int(i): (n, o) for i, n, o in zip(idx, normal, overlap, strict=True)}
    assert by[0][0].tolist() == [0.0, 0.0, -1.0] and by[0][1] == pytest.approx(0.1 * R)
    assert by[1][0].tolist() == [0.0, 0.0, 1.0] and by[1][1] == pytest.approx(0.2 * R)
    side = 0.011 * math.cos(math.pi / 74)  # the polygon's apothem: less than the radius
    assert by[2][0][0] > 0.99 and by[2][1] < 0.11 * R
    assert by[2][1] == pytest.approx(pos[2, 0] * by[2][0][0] + R - side, rel=1e-9)


def test_no_contact_no_limit() -> None:
    apart = state([(R, 0.0, 0.0, 0.5), (R, 4.0 * R, 0.0, 0.5)])
    net = tl.network(apart, MATERIALS, "steel", INTERACTIONS, "sjkr", gap=1.0, die=None)
    assert net.n_sphere_contacts == net.n_wall_contacts == 0
    assert tl.modes(net) == [] and tl.timestep_limit(net) is None


def test_the_limit_repeats_to_the_last_digit() -> None:
    """results.json must repeat when a job is re-measured: no random start anywhere."""
    rng = np.random.default_rng(3)
    rows = [(R, *(rng.uniform(-2.2e-3, 2.2e-3, 2)), z) for z in (1.0e-3, 2.8e-3, 4.6e-3)
            for _ in range(30)]
    bed = state(rows)
    nets = [tl.network(bed, MATERIALS, "steel", INTERACTIONS, "sjkr", gap=5.5e-3,
                       die=(3e-3, 24)) for _ in range(2)]
    assert nets[0].n_sphere_contacts > 20  # a packed bed: eigsh, not the dense path
    assert len(nets[0].mass) > 200
    first, second = (tl.timestep_limit(n) for n in nets)
    assert first == second


def test_growth_by_the_factors_is_growth_by_k_and_c() -> None:
    """growth_rate applies Bᵀ D B (the contacts' blocks) instead of K and C: the same map."""
    import dataclasses

    rng = np.random.default_rng(5)
    rows = [(R, *(rng.uniform(-2.2e-3, 2.2e-3, 2)), z) for z in (1.0e-3, 2.8e-3, 4.6e-3)
            for _ in range(30)]
    net = tl.network(state(rows), MATERIALS, "steel", INTERACTIONS, "sjkr2", gap=5.5e-3,
                     die=(3e-3, 24))
    assert net.factors is not None and net.n_sphere_contacts > 20
    b = net.factors[0]
    # per sphere contact an identity block (3 entries) and a lever block (6) per body;
    # their zeros are not stored (36 entries per contact with them)
    assert b.nnz <= 18 * net.n_sphere_contacts + 9 * net.n_wall_contacts
    dense = dataclasses.replace(net, factors=None)
    limit = tl.timestep_limit(net)
    assert limit is not None
    for dt in (0.9 * limit.timestep_limit, 1.1 * limit.timestep_limit):
        assert tl.growth_rate(net, dt, steps=400) == pytest.approx(
            tl.growth_rate(dense, dt, steps=400), rel=1e-9, abs=1e-12)
    assert tl.timestep_limit(dense) == limit
