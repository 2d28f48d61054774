"""The parts of the YADE cohesion callback that run without YADE.

The friction caps and the sliding correction on constructed contact batches, the
Verlet pair list and its cohesion forces, the per-pair cache of YADE's contact
physics: each against values worked out by hand (closed forms), with stand-ins for
YADE's interactions. The callback as a whole runs in YADE in ``test_contact_yade.py``
and the backend tests.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from comparison.yade import caps
from comparison.yade.batch import ContactBatch, slide
from comparison.yade.bodies import FACET_REF_RADIUS_FACTOR, Bodies
from comparison.yade.contacts import PhysCache
from comparison.yade.model import ContactModel
from comparison.yade.pairs import VerletPairs, pairs_bruteforce

E = 0.5


def bodies(radius, **kw) -> Bodies:
    n = len(radius)
    return Bodies.build(radius, [1e7] * n, [0.3] * n, [1e-3] * n, E, **kw)


# ------------------------------------------------------------------ caps


def test_reduced_cap_is_mu_times_the_applied_normal_force_minus_cohesion():
    fhm = np.array([3.0, -2.0, 1.0])
    fcoh = np.array([1.0, 0.5, 4.0])
    # clipped: F_HM applied = (3, 0, 1)
    assert caps.reduced_cap(0.5, fhm, fcoh, unclip=False).tolist() == [1.0, 0.25, 1.5]
    # unclipped: (3, -2, 1)
    assert caps.reduced_cap(0.5, fhm, fcoh, unclip=True).tolist() == [1.0, 1.25, 1.5]
    mu = np.array([0.5, 1.0, 0.0])
    assert caps.reduced_cap(mu, fhm, fcoh, unclip=True).tolist() == [1.0, 2.5, 0.0]


@pytest.mark.parametrize(
    ("kw", "strategy", "before"),
    [
        ({"law": "none", "friction_cap": "hertz"}, caps.YadeCap, False),
        ({"law": "sjkr2", "friction_cap": "hertz"}, caps.YadeCap, False),
        ({"law": "sjkr2", "friction_cap": "hertz", "secant_shear": True}, caps.YadeCap, True),
        ({"law": "sjkr2", "friction_cap": "hertz_minus_cohesion"}, caps.TanCap, True),
        ({"law": "none", "friction_cap": "hertz_minus_cohesion"}, caps.YadeCap, False),
        (
            {"law": "none", "friction_cap": "hertz_minus_cohesion", "callback_cap": True},
            caps.TanCap,
            True,
        ),
        (
            {"law": "sjkr", "friction_cap": "hertz_minus_cohesion", "wall_cohesion": True},
            caps.CorrectCap,
            False,
        ),
    ],
)
def test_make_cap_picks_the_strategy_of_the_model(kw, strategy, before):
    k = 0.0 if kw["law"] == "none" else 1e5
    model = ContactModel(kw.pop("law"), k, 0.4, E, **kw)
    cap = caps.make_cap(SimpleNamespace(model=model))
    assert type(cap) is strategy
    assert cap.needs_before is before
    assert cap.mode == {caps.YadeCap: "bulk", caps.TanCap: "tan"}.get(strategy, "correct")


def test_secant_shear_does_not_combine_with_capping_walls():
    model = ContactModel(
        "sjkr",
        1e5,
        0.4,
        E,
        friction_cap="hertz_minus_cohesion",
        wall_cohesion=True,
        secant_shear=True,
    )
    with pytest.raises(ValueError, match="secant_shear"):
        caps.make_cap(SimpleNamespace(model=model))


# ------------------------------------------------------------------ sliding correction


def inter(shear_force, contact_point=(0.0, 0.0, 0.0)):
    phys = SimpleNamespace(shearForce=tuple(shear_force), shearElastic=None, isSliding=False)
    return SimpleNamespace(phys=phys, geom=SimpleNamespace(contactPoint=contact_point))


def test_slide_rescales_to_the_cap_and_corrects_force_and_torque():
    # column 0: sphere 0 - sphere 1, |Fs| = 5 > cap 2.5; column 1: sticks (|Fs| = 1 < 2);
    # column 2: sphere 2 (id2) on facet 3, |Fs| = 2 > cap 1
    inters = [inter((4.0, 4.0, 0.0)), inter((1.0, 0.0, 0.0)), inter((0.0, 3.0, 0.0), (0, 0, 1))]
    batch = ContactBatch(
        interactions=inters,
        id1=np.array([0, 0, 3]),
        id2=np.array([1, 2, 2]),
        normal=np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 1.0]]),
        arm1=np.array([0.5, 1.0, 0.0]),
        arm2=np.array([0.25, 1.0, 0.0]),
        shear=np.array([[3.0, 1.0, 0.0], [4.0, 0.0, 2.0], [0.0, 0.0, 0.0]]),
        sphere_pair=np.array([True, True, False]),
        cap=np.array([2.5, 2.0, 1.0]),
    )
    assert batch.shear_norm.tolist() == [5.0, 1.0, 2.0]
    rows = batch.sliding()
    assert rows.tolist() == [0, 2]
    x = np.zeros((3, 3))
    x[:, 2] = (0.0, 0.0, 2.0)
    fx = np.zeros((4, 3))
    tq = np.zeros((3, 3))
    split = {"contacts": 0.0}
    slide(batch, rows, x, fx, tq, 3, split)
    # column 0: new = (1.5, 2, 0), YADE applied (4, 4, 0): id1 gets +(2.5, 2, 0)
    p = inters[0].phys
    assert p.shearElastic == p.shearForce == [1.5, 2.0, 0.0] and p.isSliding
    assert inters[1].phys.shearElastic is None and not inters[1].phys.isSliding
    # column 2: new = (0, 1, 0), applied (0, 3, 0): the facet (id1) gets +(0, 2, 0)
    assert inters[2].phys.shearElastic == [0.0, 1.0, 0.0]
    np.testing.assert_array_equal(fx[0], [2.5, 2.0, 0.0])
    np.testing.assert_array_equal(fx[1], [-2.5, -2.0, 0.0])
    np.testing.assert_array_equal(fx[2], [0.0, -2.0, 0.0])
    np.testing.assert_array_equal(fx[3], [0.0, 2.0, 0.0])
    # torques: n x d1 = (0, 0, 1) x (2.5, 2, 0) = (-2, 2.5, 0), times each lever; the
    # wall sphere is id2: -(cp - x2) x d1 = -(0, 0, -1) x (0, 2, 0) = (-2, 0, 0)
    np.testing.assert_array_equal(tq[0], [-1.0, 1.25, 0.0])
    np.testing.assert_array_equal(tq[1], [-0.5, 0.625, 0.0])
    np.testing.assert_array_equal(tq[2], [-2.0, 0.0, 0.0])


# ------------------------------------------------------------------ Verlet pairs


def test_bodies_facet_terms_use_yades_facet_radius():
    b = bodies([1e-3, 2e-3], facets={5: (2e7, 0.25)}, rigid_groups=[[5]])
    assert b.size == 6 and b.facet_set == {5} and b.vel_key[5] == 6
    _, rstar, mstar = b.facet_terms(np.array([1]), np.array([5]))
    assert rstar[0] == pytest.approx(2e-3 * FACET_REF_RADIUS_FACTOR / (1 + FACET_REF_RADIUS_FACTOR))
    assert mstar[0] == 1e-3
    with pytest.raises(ValueError, match="after the sphere ids"):
        bodies([1e-3, 2e-3], facets={1: (2e7, 0.25)})
    with pytest.raises(ValueError, match="facet ids only"):
        bodies([1e-3, 2e-3], facets={5: (2e7, 0.25)}, rigid_groups=[[0, 5]])


def line_of_spheres():
    """Spheres of radius 1 at x = 0, 1.9, 4.05, 10: overlaps 0.1, -0.15 (in the skin)."""
    x = np.zeros((3, 4))
    x[0] = (0.0, 1.9, 4.05, 10.0)
    return x


def test_pair_list_keeps_the_pairs_within_the_skin_and_rebuilds_after_half_of_it():
    seen = []
    pairs = VerletPairs(
        bodies([1.0] * 4),
        0.2,
        law="sjkr2",
        k=0.0,
        hertz=False,
        on_rebuild=lambda pi, pj: seen.append((pi.tolist(), pj.tolist())),
    )
    x = line_of_spheres()
    np.testing.assert_allclose(pairs.overlaps(x), [0.1, -0.15], rtol=1e-12)
    assert (pairs.pi.tolist(), pairs.pj.tolist()) == ([0, 1], [1, 2])
    assert seen == [([0, 1], [1, 2])] and pairs.rebuilds == 1
    half = 0.5 * 0.2 / math.sqrt(3.0)
    x[0, 3] -= 0.9 * half  # within the bound: no rebuild
    pairs.overlaps(x)
    assert pairs.rebuilds == 1
    x[0, 3] = 10.0 - 1.1 * half  # past it (one component: sqrt(3) times the bound)
    pairs.overlaps(x)
    assert pairs.rebuilds == 2
    x[0, 3] = 4.05 + 2.0 + 0.1  # sphere 3 moves next to sphere 2: a new pair
    np.testing.assert_allclose(pairs.overlaps(x), [0.1, -0.15, -0.1], rtol=1e-12)
    assert pairs.rebuilds == 3 and seen[-1] == ([0, 1, 2], [1, 2, 3])


def test_pair_list_rejects_a_non_positive_skin():
    with pytest.raises(ValueError, match="skin"):
        VerletPairs(bodies([1.0, 1.0]), 0.0, law="sjkr2", k=0.0, hertz=False)


def test_bruteforce_pairs_are_the_pairs_closer_than_the_cutoff():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0.0, 1.0, (300, 3))
    got = {tuple(p) for p in pairs_bruteforce(pts, 0.15, block=64).tolist()}
    d = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
    want = {(i, j) for i, j in zip(*np.nonzero(d < 0.15), strict=True) if i < j}
    assert got == want and len(want) > 100


def test_pair_step_adds_the_sjkr2_cohesion_force_of_touching_pairs():
    k = 1e4
    r = [1.0, 0.5, 1.0, 1.0]
    pairs = VerletPairs(bodies(r), 0.2, law="sjkr2", k=k, hertz=False)
    x = np.zeros((3, 4))
    x[0] = (0.0, 1.4, 2.95, 10.0)  # overlaps 0.1 (0-1) and -0.05 (1-2)
    fx = np.zeros((4, 3))
    step = pairs.step(x, None, fx, unclip=False)
    assert step is not None and step.touching == 1
    # F = k 4 pi R* delta, R* = 1 * 0.5 / 1.5, pulling the two spheres together
    f = k * 4.0 * math.pi * (0.5 / 1.5) * 0.1
    np.testing.assert_allclose(fx[0], [f, 0.0, 0.0], rtol=1e-12)
    np.testing.assert_allclose(fx[1], [-f, 0.0, 0.0], rtol=1e-12)
    assert not fx[2:].any()


def test_pair_step_with_hertz_returns_the_forces_and_unclips():
    b = bodies([1e-3, 1e-3])
    pairs = VerletPairs(b, 2e-4, law="sjkr2", k=0.0, hertz=True)
    x = np.zeros((3, 2))
    x[0, 1] = 2e-3 - 1e-5
    v = np.zeros((3, 2))
    v[0, 1] = 1.0  # separating at 1 m/s: the damping makes F_HM attractive
    fx = np.zeros((2, 3))
    step = pairs.step(x, v, fx, unclip=True, hertz=True)
    assert step is not None and step.fcoh.tolist() == [0.0]
    np.testing.assert_allclose(step.delta, [1e-5], rtol=1e-9)
    ystar, rstar, mstar = b.pair_terms(np.array([0]), np.array([1]))
    want = b.hertz(step.delta, np.array([-1.0]), ystar, rstar, mstar)
    np.testing.assert_allclose(step.fhm, want, rtol=1e-12)
    assert want[0] < 0.0
    # only the attractive part is added (YADE applies the repulsive one)
    np.testing.assert_allclose(fx[0], [-want[0], 0.0, 0.0], rtol=1e-12)
    v[0, 1] = -1.0  # approaching: F_HM repulsive, all YADE's
    fx = np.zeros((2, 3))
    step = pairs.step(x, v, fx, unclip=True, hertz=True)
    assert step is not None and step.fhm[0] > 0.0 and not fx.any()


# ------------------------------------------------------------------ contact cache


class FakeInteractions:
    """YADE's ``O.interactions`` for the cache: (i, j) -> overlap, counting lookups."""

    def __init__(self, overlaps: dict[tuple[int, int], float]) -> None:
        self.overlaps = overlaps
        self.phys = {k: SimpleNamespace(shearElastic=np.array([1.0, 2.0, 2.0])) for k in overlaps}
        self.lookups = 0

    def has(self, i: int, j: int) -> bool:
        self.lookups += 1
        return (i, j) in self.overlaps

    def __getitem__(self, key: tuple[int, int]) -> SimpleNamespace:
        geom = SimpleNamespace(penetrationDepth=self.overlaps[key])
        return SimpleNamespace(isReal=True, phys=self.phys[key], geom=geom)


def test_cache_asks_yade_once_then_knows_live_contacts_and_rescales_their_shear():
    pi, pj = np.array([0, 1, 2]), np.array([1, 2, 3])
    rsum = np.full(3, 2.0)
    inters = FakeInteractions({(0, 1): 0.125, (1, 2): 0.25})
    omega = SimpleNamespace(iter=10, interactions=inters)
    cache = PhysCache(omega, 4, {"contacts": 0.0})
    cache.remap(pi, pj)
    # first call: every touching pair is looked up
    live = cache.live(np.array([0.125, 0.25, -0.0625]), pi, pj, rsum)
    assert live.tolist() == [0, 1] and inters.lookups == 2
    # next step: known from the previous overlaps, no lookup; (2, 3) starts now
    omega.iter = 11
    delta = np.array([0.5, 0.0625, 0.0625])
    live = cache.live(delta, pi, pj, rsum)
    assert live.tolist() == [0, 1] and inters.lookups == 2
    cache.write(live, delta, [0.5, 0.25], secant=True)
    # k_s ~ sqrt(delta): shearElastic *= sqrt(0.5 / 0.125) = 2 and sqrt(0.0625 / 0.25) = 1/2
    p01, p12 = inters.phys[0, 1], inters.phys[1, 2]
    assert p01.shearElastic.tolist() == [2.0, 4.0, 4.0]
    assert p12.shearElastic.tolist() == [0.5, 1.0, 1.0]
    assert (p01.tangensOfFrictionAngle, p12.tangensOfFrictionAngle) == (0.5, 0.25)
    # a gap in the steps: the history is unknown again, so YADE is asked
    omega.iter = 13
    cache.live(delta, pi, pj, rsum)
    assert inters.lookups == 5


def test_cache_carries_its_entries_over_a_rebuilt_list():
    inters = FakeInteractions({(0, 1): 0.1, (1, 2): 0.2})
    omega = SimpleNamespace(iter=0, interactions=inters)
    cache = PhysCache(omega, 4, {"contacts": 0.0})
    pi, pj = np.array([0, 1]), np.array([1, 2])
    cache.remap(pi, pj)
    cache.live(np.array([0.1, 0.2]), pi, pj, np.full(2, 2.0))
    # the rebuilt list drops (0, 1) and adds (0, 3) before (1, 2)
    new_i, new_j = np.array([0, 1]), np.array([3, 2])
    order = np.lexsort((new_j, new_i))
    cache.remap(new_i[order], new_j[order])
    assert cache.phys.tolist() == [None, inters.phys[1, 2]]
    assert cache.ok.tolist() == [False, True]
    assert cache.delta_prev.tolist() == [-1.0, 0.2]
    omega.iter = 1
    live = cache.live(np.array([0.05, 0.2]), new_i[order], new_j[order], np.full(2, 2.0))
    assert live.tolist() == [1] and inters.lookups == 2  # (0, 3) starts now: not live
