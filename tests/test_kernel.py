"""The compiled sphere–sphere pass (:func:`comparison.yade.kernel.pair_forces`), without YADE.

Closed forms for one contact (Hertz + damping, cohesion, the first shear increment, the
cap, the secant rule), the compiled function against its own plain-Python body over
many steps of a random bed, and Newton's third law. The pass against YADE's own
Hertz–Mindlin, step by step: ``test_contact_yade.py`` (``callback_cap``).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from comparison import laws
from comparison.yade import kernel
from comparison.yade.pairs import law_constants

R, RHO, YOUNG, NU, E_REST, MU = 1e-3, 2500.0, 1e7, 0.3, 0.5, 0.4
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
BETA = laws.yade_beta(E_REST)
DT = 1e-6


def constants(pi, pj, radius, law="sjkr2", k=1e5):
    ystar = laws.effective_young(YOUNG, NU)
    gstar = laws.effective_shear(YOUNG, NU)
    rstar = laws.equivalent_radius(radius[pi], radius[pj])
    mstar = laws.equivalent_mass(np.full(pi.size, MASS), np.full(pi.size, MASS))
    code, coh = law_constants(law, k, radius[pi], radius[pj])
    kno = 4.0 / 3.0 * ystar * np.sqrt(rstar)
    kso = 8.0 * gstar * np.sqrt(rstar)
    return kno, kso, np.asarray(mstar, float), code, coh


def run(x, v, w, radius, pi, pj, *, law="sjkr2", k=1e5, cap=kernel.CAP_REDUCED, clip=False,
        history=kernel.HISTORY_SECANT, state=None, fresh=False, ratchet=False,
        fn=kernel.pair_forces):  # fmt: skip
    kno, kso, mstar, code, coh = constants(pi, pj, radius, law, k)
    m = pi.size
    if state is None:
        state = (np.zeros((m, 3)), np.zeros((m, 3)), np.zeros(m), np.zeros(m, dtype=np.bool_))
    f = np.zeros_like(x)
    t = np.zeros_like(x)
    out = np.zeros((m, 6))
    touching = fn(x, v, w, radius, pi, pj, kno, kso, mstar, coh, code, BETA, BETA, MU, cap,
                  clip, history, ratchet, DT, fresh, *state, f, t, out)  # fmt: skip
    return f, t, out, state, touching


def pair(delta, v2=(0.0, 0.0, 0.0), w1=(0.0, 0.0, 0.0)):
    x = np.array([[0.0, 0.0, 0.0], [2 * R - delta, 0.0, 0.0]])
    v = np.array([[0.0, 0.0, 0.0], list(v2)])
    w = np.array([list(w1), [0.0, 0.0, 0.0]])
    return x, v, w, np.full(2, R), np.array([0]), np.array([1])


def test_head_on_normal_force_is_hertz_plus_damping_minus_cohesion():
    delta, vn = 2e-5, -0.3  # sphere 2 approaches at 0.3 m/s
    x, v, w, r, pi, pj = pair(delta, v2=(vn, 0.0, 0.0))
    f, t, out, _, touching = run(x, v, w, r, pi, pj)
    ystar = laws.effective_young(YOUNG, NU)
    rstar = R / 2
    fhm = laws.hertz_normal_force(delta, -vn, ystar, rstar, MASS / 2, E_REST)
    fcoh = laws.cohesion_force("sjkr2", 1e5, delta, R, R)
    assert touching == 1
    assert out[0, 0] == pytest.approx(fhm, rel=1e-12)
    assert out[0, 1] == pytest.approx(fcoh, rel=1e-12)
    # sphere 2 is pushed along +x by F_HM - F_coh, sphere 1 the opposite way
    assert f[1, 0] == pytest.approx(fhm - fcoh, rel=1e-12)
    np.testing.assert_array_equal(f[0], -f[1])
    assert not t.any() and not out[0, 2] and not out[0, 4]


def test_separating_contact_is_clipped_only_when_asked():
    x, v, w, r, pi, pj = pair(1e-6, v2=(2.0, 0.0, 0.0))  # fast apart: damping wins
    f, *_ = run(x, v, w, r, pi, pj, law="none", k=0.0, clip=False)
    assert f[1, 0] < 0.0  # LIGGGHTS 3.8: the viscous part attracts
    f, *_ = run(x, v, w, r, pi, pj, law="none", k=0.0, clip=True)
    assert f[1, 0] == 0.0  # YADE's Mindlin: clipped


def test_first_shear_increment_sticks_with_damping_then_slides_at_the_cap():
    delta, vt = 2e-5, 1e-3
    x, v, w, r, pi, pj = pair(delta, v2=(0.0, vt, 0.0))
    f, t, out, state, _ = run(x, v, w, r, pi, pj, law="none", k=0.0, cap=kernel.CAP_HERTZ)
    ks = 8.0 * laws.effective_shear(YOUNG, NU) * math.sqrt(R / 2 * delta)
    cs = 2.0 * math.sqrt(MASS / 2 * ks) * BETA
    assert state[0][0, 1] == pytest.approx(-ks * vt * DT, rel=1e-12)  # elastic on 2
    assert f[1, 1] == pytest.approx(-ks * vt * DT - cs * vt, rel=1e-12)
    # the torque about each centre: lever r - delta/2 along the normal
    assert t[1, 2] == pytest.approx(-(R - delta / 2) * f[1, 1], rel=1e-12)
    assert t[0, 2] == pytest.approx(t[1, 2], rel=1e-12)
    assert out[0, 4] == 0.0
    # fast: the elastic part exceeds mu F_n, the contact slides, no damping
    x, v, w, r, pi, pj = pair(delta, v2=(0.0, 1e4, 0.0))
    f, t, out, state, _ = run(x, v, w, r, pi, pj, law="none", k=0.0, cap=kernel.CAP_HERTZ)
    assert out[0, 4] == 1.0
    assert abs(f[1, 1]) == pytest.approx(MU * out[0, 0], rel=1e-12)
    assert state[0][0, 1] == pytest.approx(f[1, 1], rel=1e-15)


def test_reduced_cap_takes_the_cohesion_out_of_the_normal_force():
    delta = 2e-5
    x, v, w, r, pi, pj = pair(delta, v2=(0.0, 1e4, 0.0))
    f, _, out, _, _ = run(x, v, w, r, pi, pj, k=3e6, cap=kernel.CAP_REDUCED)
    assert out[0, 1] > 0.0 and out[0, 4] == 1.0
    assert abs(f[1, 1]) == pytest.approx(MU * abs(out[0, 0] - out[0, 1]), rel=1e-12)


@pytest.mark.parametrize("history", [kernel.HISTORY_SECANT, kernel.HISTORY_INCREMENTAL])
def test_secant_history_is_displacement_times_the_current_stiffness(history):
    """Shear at one overlap, then a second step at 4x the overlap with no motion."""
    x, v, w, r, pi, pj = pair(1e-5, v2=(0.0, 1e-3, 0.0))
    _, _, _, state, _ = run(x, v, w, r, pi, pj, law="none", k=0.0, history=history)
    first = state[0][0, 1]
    x, v, w, r, pi, pj = pair(4e-5)
    _, _, _, state, _ = run(x, v, w, r, pi, pj, law="none", k=0.0, history=history,
                            state=state)  # fmt: skip
    # secant: k_s ~ sqrt(delta) doubles the elastic force; incremental keeps it
    factor = 2.0 if history == kernel.HISTORY_SECANT else 1.0
    assert state[0][0, 1] == pytest.approx(factor * first, rel=1e-12)


def test_a_fresh_step_makes_no_shear_increment():
    x, v, w, r, pi, pj = pair(2e-5, v2=(0.0, 1e-3, 0.0))
    f, _, _, state, _ = run(x, v, w, r, pi, pj, law="none", k=0.0, fresh=True)
    assert not state[0].any() and f[1, 1] < 0.0  # the damping part only


def test_spin_turns_the_history_with_the_contact():
    """A contact spun about its normal: the stored force turns, its magnitude stays."""
    x, v, w, r, pi, pj = pair(2e-5, v2=(0.0, 1e-3, 0.0))
    _, _, _, state, _ = run(x, v, w, r, pi, pj, law="none", k=0.0)
    before = state[0][0].copy()
    x, v, w, r, pi, pj = pair(2e-5, w1=(1e3, 0.0, 0.0))  # twist about x, no sliding
    state[0][0] = before
    run(x, v, w, r, pi, pj, law="none", k=0.0, state=state)
    after = state[0][0]
    assert after[2] != 0.0  # turned out of y
    assert np.linalg.norm(after) == pytest.approx(np.linalg.norm(before), rel=1e-5)


def random_bed(seed: int, n: int = 40):
    rng = np.random.default_rng(seed)
    radius = rng.uniform(0.8e-3, 1.2e-3, n)
    x = rng.uniform(0.0, 6e-3, (n, 3))
    v = rng.normal(0.0, 0.05, (n, 3))
    w = rng.normal(0.0, 50.0, (n, 3))
    pi, pj = np.triu_indices(n, 1)
    d = np.linalg.norm(x[pi] - x[pj], axis=1)
    keep = d < radius[pi] + radius[pj] + 0.5e-3
    return x, v, w, radius, pi[keep].astype(np.int64), pj[keep].astype(np.int64)


@pytest.mark.parametrize(
    ("law", "cap", "clip", "history"),
    list(itertools.product(("sjkr", "sjkr2", "none"), (0, 1), (False, True), (0, 1))),
)
def test_compiled_pass_is_its_python_body_over_many_steps(law, cap, clip, history):
    """Twenty steps of a random bed (contacts made and broken): compiled == plain Python."""
    x, v, w, radius, pi, pj = random_bed(7)
    k = 0.0 if law == "none" else 2e5
    states = []
    for fn in (kernel.pair_forces, kernel.pair_forces.py_func):
        xs, state, forces = x.copy(), None, []
        for _ in range(20):
            f, t, out, state, touching = run(
                xs, v, w, radius, pi, pj, law=law, k=k, cap=cap, clip=clip, history=history,
                state=state, fn=fn,
            )
            forces.append((f, t, out, touching))
            xs = xs + v * 2e-3  # large moves: contacts start and end
        states.append((forces, state))
    (fa, sa), (fb, sb) = states
    assert any(step[3] > 0 for step in fa)
    for (f1, t1, o1, n1), (f2, t2, o2, n2) in zip(fa, fb, strict=True):
        assert n1 == n2
        np.testing.assert_allclose(f1, f2, rtol=1e-13, atol=1e-18)
        np.testing.assert_allclose(t1, t2, rtol=1e-13, atol=1e-21)
        np.testing.assert_allclose(o1, o2, rtol=1e-13, atol=1e-18)
    for a, b in zip(sa, sb, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-21)


def test_forces_sum_to_zero_and_momentum_is_kept():
    x, v, w, radius, pi, pj = random_bed(11)
    f, t, _, _, touching = run(x, v, w, radius, pi, pj)
    assert touching > 5
    scale = np.abs(f).max()
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12 * scale)
    # angular momentum about the origin: sum of x × f + t vanishes
    total = np.cross(x, f).sum(axis=0) + t.sum(axis=0)
    np.testing.assert_allclose(total, 0.0, atol=1e-12 * scale * 6e-3)


def test_max_step_is_the_largest_component_moved():
    a = np.zeros((3, 3))
    b = a.copy()
    b[1, 2] = -0.5
    b[2, 0] = 0.25
    assert kernel.max_step(b, a) == 0.5
    assert kernel.max_step.py_func(b, a) == 0.5


def test_ratcheting_kinematics_scale_the_translation_and_take_the_full_radius():
    """YADE's default Ig2 (``avoidGranularRatcheting``): the shear increment's translation
    part times (r1 + r2)/(r1 + r2 − δ), the spins' lever the full radius; the normal
    damping keeps the plain relative velocity."""
    delta, vt, spin = 2e-4, 1e-3, 2.0
    x, v, w, r, pi, pj = pair(delta, v2=(0.0, vt, 0.0))
    args = {"law": "none", "k": 0.0, "cap": kernel.CAP_HERTZ}
    _, _, _, plain, _ = run(x, v, w, r, pi, pj, **args)
    _, _, _, ratch, _ = run(x, v, w, r, pi, pj, ratchet=True, **args)
    alpha = 2 * R / (2 * R - delta)
    assert ratch[0][0, 1] == pytest.approx(alpha * plain[0][0, 1], rel=1e-12)
    x, v, w, r, pi, pj = pair(delta, w1=(0.0, 0.0, spin))  # sphere 1 spins about z
    _, _, _, plain, _ = run(x, v, w, r, pi, pj, **args)
    _, _, _, ratch, _ = run(x, v, w, r, pi, pj, ratchet=True, **args)
    assert ratch[0][0, 1] == pytest.approx(plain[0][0, 1] * R / (R - delta / 2), rel=1e-12)
