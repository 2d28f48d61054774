"""Initial packing: non-overlapping, inside the factory, byte-identical per seed."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.inputs.packing import (
    Cylinder,
    PackingError,
    min_gap,
    pack_cylinder,
    placement_order,
    solid_fraction,
)
from comparison.inputs.particles import make_particles

CYL = Cylinder(radius=0.010, bottom=0.0, top=0.025)


@pytest.fixture(scope="module", params=["MP", "UD", "ND"])
def packed(request, study):
    plist = make_particles(study, request.param)
    return plist, pack_cylinder(plist.radius, CYL, seed=1, clearance=2e-5)


def test_no_overlap_and_clearance(packed):
    plist, pos = packed
    assert min_gap(pos, plist.radius) >= 2e-5 * (1 - 1e-9)


def test_inside_the_factory(packed):
    plist, pos = packed
    r = plist.radius
    rho = np.hypot(pos[:, 0], pos[:, 1])
    assert np.all(rho + r <= CYL.radius - 2e-5 + 1e-15)
    assert np.all(pos[:, 2] - r >= CYL.bottom + 2e-5 - 1e-15)
    assert np.all(pos[:, 2] + r <= CYL.top - 2e-5 + 1e-15)


def test_solid_fraction_of_the_study(packed):
    plist, _ = packed
    assert solid_fraction(plist.radius, CYL) == pytest.approx(0.343, abs=0.002)


def test_bed_is_poured_from_the_bottom(packed):
    """Every sphere rests on the floor or on another sphere (deposition)."""
    plist, pos = packed
    r = plist.radius
    on_floor = pos[:, 2] - r <= 2e-5 * (1 + 1e-6) + 1e-12
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) - r[:, None] - r[None]
    np.fill_diagonal(d, np.inf)
    touching_below = ((d <= 2e-5 * 1.001 + 1e-12) & (pos[None, :, 2] < pos[:, None, 2])).any(1)
    assert np.all(on_floor | touching_below)


def test_same_seed_same_bits(study):
    plist = make_particles(study, "UD")
    a = pack_cylinder(plist.radius, CYL, seed=7, clearance=2e-5)
    b = pack_cylinder(plist.radius, CYL, seed=7, clearance=2e-5)
    c = pack_cylinder(plist.radius, CYL, seed=8, clearance=2e-5)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)


def test_materials_are_mixed(study):
    """Placement order is random within a class, so Material 2 is not all on top."""
    plist = make_particles(study, "MP")
    pos = pack_cylinder(plist.radius, CYL, seed=1, clearance=2e-5)
    z1 = pos[plist.material == 0, 2].mean()
    z2 = pos[plist.material == 1, 2].mean()
    assert abs(z1 - z2) < 0.002


def test_largest_first():
    r = np.array([1.0, 3.0, 2.0, 3.0])
    order = placement_order(r, 1)
    assert list(r[order]) == [3.0, 3.0, 2.0, 1.0]


def test_too_many_particles_is_an_error():
    with pytest.raises(PackingError, match="of 2000 particles fit"):
        pack_cylinder(np.full(2000, 1.05e-3), Cylinder(0.005, 0.0, 0.01), seed=1)
    with pytest.raises(PackingError, match="does not fit"):
        pack_cylinder(np.array([0.02]), CYL, seed=1)
