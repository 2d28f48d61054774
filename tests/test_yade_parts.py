"""The parts of the YADE cohesion callback that run without YADE.

The bodies' constants, the Verlet pair list, the laws' constants of the compiled pass
and the friction angles of the materials: each against values worked out by hand
(closed forms) (the compiled pass itself: ``test_kernel.py``; the sphere–facet pass:
``test_facet_pass.py``). The callback as a
whole runs in YADE in ``test_contact_yade.py`` and the backend tests.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from comparison import laws
from comparison.yade import kernel
from comparison.yade.bodies import Bodies
from comparison.yade.model import UNCAPPED_FRICTION_ANGLE, ContactModel
from comparison.yade.pairs import VerletPairs, law_constants, pairs_bruteforce

E = 0.5


def bodies(radius, **kw) -> Bodies:
    n = len(radius)
    return Bodies.build(radius, [1e7] * n, [0.3] * n, [1e-3] * n, E, **kw)


# ------------------------------------------------------------------ Verlet pairs


def test_bodies_hold_the_facets_after_the_spheres():
    b = bodies([1e-3, 2e-3], facets={5: (2e7, 0.25)}, rigid_groups=[[5]])
    assert b.size == 6 and b.facet_set == {5} and b.vel_key[5] == 6
    assert b.young_by_id[5] == 2e7 and b.poisson_by_id[5] == 0.25
    with pytest.raises(ValueError, match="after the sphere ids"):
        bodies([1e-3, 2e-3], facets={1: (2e7, 0.25)})
    with pytest.raises(ValueError, match="facet ids only"):
        bodies([1e-3, 2e-3], facets={5: (2e7, 0.25)}, rigid_groups=[[0, 5]])


def line_of_spheres():
    """Spheres of radius 1 at x = 0, 1.9, 4.05, 10: overlaps 0.1, -0.15 (in the skin)."""
    x = np.zeros((4, 3))
    x[:, 0] = (0.0, 1.9, 4.05, 10.0)
    return x


def overlaps(pairs, x):
    pairs.update(x)
    d = x[pairs.pi] - x[pairs.pj]
    r = pairs.bodies.radius
    return r[pairs.pi] + r[pairs.pj] - np.sqrt(np.einsum("ij,ij->i", d, d))


def test_pair_list_keeps_the_pairs_within_the_skin_and_rebuilds_after_half_of_it():
    seen = []
    pairs = VerletPairs(
        bodies([1.0] * 4),
        0.2,
        on_rebuild=lambda pi, pj: seen.append((pi.tolist(), pj.tolist())),
    )
    x = line_of_spheres()
    np.testing.assert_allclose(overlaps(pairs, x), [0.1, -0.15], rtol=1e-12)
    assert (pairs.pi.tolist(), pairs.pj.tolist()) == ([0, 1], [1, 2])
    assert seen == [([0, 1], [1, 2])] and pairs.rebuilds == 1
    half = 0.5 * 0.2 / math.sqrt(3.0)
    x[3, 0] -= 0.9 * half  # within the bound: no rebuild
    overlaps(pairs, x)
    assert pairs.rebuilds == 1
    x[3, 0] = 10.0 - 1.1 * half  # past it (one component: sqrt(3) times the bound)
    overlaps(pairs, x)
    assert pairs.rebuilds == 2
    x[3, 0] = 4.05 + 2.0 + 0.1  # sphere 3 moves next to sphere 2: a new pair
    np.testing.assert_allclose(overlaps(pairs, x), [0.1, -0.15, -0.1], rtol=1e-12)
    assert pairs.rebuilds == 3 and seen[-1] == ([0, 1, 2], [1, 2, 3])


def test_pair_list_rejects_a_non_positive_skin():
    with pytest.raises(ValueError, match="skin"):
        VerletPairs(bodies([1.0, 1.0]), 0.0)


def test_bruteforce_pairs_are_the_pairs_closer_than_the_cutoff():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0.0, 1.0, (300, 3))
    got = {tuple(p) for p in pairs_bruteforce(pts, 0.15, block=64).tolist()}
    d = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
    want = {(i, j) for i, j in zip(*np.nonzero(d < 0.15), strict=True) if i < j}
    assert got == want and len(want) > 100


@pytest.mark.parametrize("law", laws.LAW_NAMES)
def test_law_constants_give_the_force_of_comparison_laws(law):
    r1, r2 = np.array([1e-3, 1.2e-3]), np.array([1e-3, 0.6e-3])
    code, coh = law_constants(law, 2e5, r1, r2)
    delta = np.array([1e-5, 3e-4])
    want = np.asarray(laws.cohesion_force(law, 2e5, delta, r1, r2))
    if law == "none":
        assert code == kernel.LAW_NONE and not coh.any()
    elif law == "sjkr":  # the disc: the kernel evaluates laws' formula at the distance
        assert code == kernel.LAW_DISC and coh.tolist() == [2e5, 2e5]
    else:
        assert code == kernel.LAW_LINEAR
        np.testing.assert_allclose(coh * delta, want, rtol=1e-14)
    assert law_constants(law, 0.0, r1, r2)[0] == kernel.LAW_NONE


def test_with_a_callback_the_particles_never_cap_the_walls():
    """The particles' angle meets only the walls' (YADE takes the smaller of the two)."""
    plain = ContactModel("none", 0.0, 0.4, E, friction_cap="hertz")
    assert not plain.needs_callback
    assert plain.friction_angle(wall=False) == pytest.approx(math.atan(0.4))
    model = ContactModel("sjkr2", 1e5, 0.4, E, wall_friction=0.3)
    assert model.needs_callback
    assert model.friction_angle(wall=False) == UNCAPPED_FRICTION_ANGLE
    assert model.friction_angle(wall=True) == pytest.approx(math.atan(0.3))
    walls = ContactModel("sjkr", 1e5, 0.4, E, wall_cohesion=True)
    assert walls.caps_walls_in_callback
    assert walls.friction_angle(wall=True) == UNCAPPED_FRICTION_ANGLE


def test_mindlin_coefficients_are_the_laws_effective_moduli():
    from comparison.yade.bodies import mindlin_coefficients

    ya, va = np.array([1e7, 2.6e8]), np.array([0.3, 0.25])
    yb, vb = np.array([1e7, 7e10]), np.array([0.3, 0.33])
    rstar = np.array([5e-4, 1e-3])
    kno, kso = mindlin_coefficients(ya, va, yb, vb, rstar)
    for k in range(2):
        e = laws.effective_young(ya[k], va[k], yb[k], vb[k])
        g = laws.effective_shear(ya[k], va[k], yb[k], vb[k])
        assert kno[k] == pytest.approx(4.0 / 3.0 * e * math.sqrt(rstar[k]), rel=1e-14)
        assert kso[k] == pytest.approx(8.0 * g * math.sqrt(rstar[k]), rel=1e-14)


def test_the_force_rows_are_made_with_the_cycle_collector_paused_and_it_is_restored():
    import gc

    from comparison.yade.callback import no_cycle_collection

    assert gc.isenabled()
    with no_cycle_collection():
        assert not gc.isenabled()
    assert gc.isenabled()
    with pytest.raises(RuntimeError), no_cycle_collection():
        raise RuntimeError("a failing addF")
    assert gc.isenabled()
    gc.disable()  # a script that runs without the collector keeps it off
    try:
        with no_cycle_collection():
            assert not gc.isenabled()
        assert not gc.isenabled()
    finally:
        gc.enable()
