"""PSD reconstruction, material split and the Rayleigh time (paper Eq. 1, Table 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comparison.inputs.particles import (
    class_counts,
    largest_remainder,
    make_particles,
    rayleigh_time_study,
    reference_particles,
)
from comparison.laws import rayleigh_time, rayleigh_time_strict


@pytest.mark.parametrize(("psd", "count"), [("MP", 556), ("UD", 922), ("ND", 698)])
def test_exact_counts(study, psd, count):
    assert make_particles(study, psd).count == count
    assert class_counts(study.psds[psd]).sum() == count


def test_ud_and_nd_hold_the_solid_volume_of_mp(study):
    """The reconstruction: same total solid volume as 556 × 2.1 mm (within rounding)."""
    v_mp = make_particles(study, "MP").volume.sum()
    for psd in ("UD", "ND"):
        v = make_particles(study, psd).volume.sum()
        assert abs(v / v_mp - 1.0) < 1e-3


def test_unrounded_counts_are_the_papers(study):
    d = np.asarray(study.psds["UD"].diameters)
    v = 556 * 0.0021**3
    assert (v / 10 / d**3).sum() == pytest.approx(921.4, abs=0.05)
    w = study.psds["ND"].fractions()
    assert (v * w / d**3).sum() == pytest.approx(697.9, abs=0.05)


def test_ud_has_equal_mass_per_class(study):
    plist = make_particles(study, "UD")
    masses = [plist.volume[plist.radius == r].sum() for r in np.unique(plist.radius)]
    assert max(masses) / min(masses) < 1.08  # whole particles: the 3 mm class has 19


def test_nd_class_counts_follow_a_gaussian_by_mass(study):
    counts = class_counts(study.psds["ND"])
    assert list(counts) == [48, 82, 116, 134, 126, 95, 57, 27, 10, 3]


@pytest.mark.parametrize("psd", ["MP", "UD", "ND"])
def test_material_split_is_80_20_by_mass(study, psd):
    plist = make_particles(study, psd)
    fr = plist.mass_fractions()
    assert fr["material1"] == pytest.approx(0.8, abs=0.005)
    assert fr["material2"] == pytest.approx(0.2, abs=0.005)
    assert set(plist.density) == {3500.0, 3000.0}


def test_particles_are_deterministic(study):
    a, b = make_particles(study, "ND"), make_particles(study, "ND")
    assert np.array_equal(a.radius, b.radius) and np.array_equal(a.material, b.material)


def test_largest_remainder():
    assert list(largest_remainder(np.array([1.0, 1.0, 1.0]), 10)) == [4, 3, 3]
    assert largest_remainder(np.array([0.2, 0.3, 0.5]), 7).sum() == 7
    with pytest.raises(ValueError):
        largest_remainder(np.array([0.0, 0.0]), 3)


def test_rayleigh_time_equation_1():
    # MP, Material 1: R = 1.05 mm, rho 3500, G = 2.5e8 / 2.5 = 1e8, nu 0.25
    t = rayleigh_time(1.05e-3, 3500.0, 1e8, 0.25)
    expected = math.pi * 1.05e-3 / (0.163 * 0.25 + 0.8766) * math.sqrt(3500 / 1e8)
    assert t == pytest.approx(expected, rel=1e-12)
    assert t == pytest.approx(2.13e-5, rel=2e-3)


def test_study_rayleigh_times(study):
    assert rayleigh_time_study(study, "MP") == pytest.approx(2.13e-5, rel=2e-3)
    assert rayleigh_time_study(study, "UD") == pytest.approx(1.22e-5, rel=5e-3)
    assert rayleigh_time_study(study, "ND") == rayleigh_time_study(study, "UD")
    # the lighter Material 2 gives the strict (smaller) bound
    strict = rayleigh_time_strict(*reference_particles(study, "MP"), study.materials)
    assert strict < rayleigh_time_study(study, "MP")
    assert strict == pytest.approx(rayleigh_time(1.05e-3, 3000.0, 1e8, 0.25))


@pytest.mark.parametrize(
    ("setup_id", "nominal"), [(1, 5), (2, 10), (3, 15), (4, 20), (5, 25), (6, 30)]
)
def test_table_2_percentages(study, setup_id, nominal):
    """Table 2's "~5 … ~30 %" column, for MP and for UD/ND."""
    setup = next(s for s in study.setups if s.id == setup_id)
    for psd in ("MP", "UD", "ND"):
        pct = 100 * setup.timestep[psd] / rayleigh_time_study(study, psd)
        assert abs(pct - nominal) <= 0.15 * nominal + 0.5, (psd, pct)
