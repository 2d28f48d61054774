"""The metrics of comparison.measure.results against answers known without the code.

Every expected value here is a closed form or a count worked out by hand for a
configuration built by hand (simple-cubic lattices, single spheres at a plane),
never a number the code printed.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from comparison.formats import SNAPSHOT_COLUMNS, SNAPSHOTS, TIMESERIES_COLUMNS
from comparison.measure import results as R

RAD = 1.05e-3  # the MP sphere radius [m]


def snap(pos: np.ndarray, r: float | np.ndarray = RAD) -> pd.DataFrame:
    """A snapshot with the given centres (ids 1..n, velocities zero)."""
    pos = np.asarray(pos, float).reshape(-1, 3)
    n = len(pos)
    return pd.DataFrame({"id": np.arange(1, n + 1), "radius": np.broadcast_to(r, n).astype(float),
                         "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
                         "vx": 0.0, "vy": 0.0, "vz": 0.0})[SNAPSHOT_COLUMNS]


def lattice(n: int, s: float, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Centres of an n × n × n simple-cubic lattice of spacing s, the first at origin + s/2."""
    k = (np.arange(n) + 0.5) * s
    g = np.stack(np.meshgrid(k, k, k, indexing="ij"), axis=-1).reshape(-1, 3)
    return g + np.asarray(origin)


def sphere(r: float) -> float:
    return 4.0 / 3.0 * math.pi * r**3


def cap(r: float, h: float) -> float:
    """Spherical cap of height h: pi h^2 (3r - h) / 3."""
    return math.pi * h * h * (3.0 * r - h) / 3.0


def lens_equal(r: float, d: float) -> float:
    """Two equal spheres at distance d: pi (4r + d)(2r - d)^2 / 12."""
    return math.pi * (4.0 * r + d) * (2.0 * r - d) ** 2 / 12.0


# ---------------------------------------------------------------- caps and lenses


def test_cap_volume_closed_form():
    r = 2.0
    assert R.cap_volume(r, 0.0) == 0.0
    assert R.cap_volume(r, r) == pytest.approx(2.0 / 3.0 * math.pi * r**3, rel=1e-15)  # hemisphere
    assert R.cap_volume(r, 2 * r) == pytest.approx(sphere(r), rel=1e-15)
    # by hand, r = 2, h = 1: pi * 1 * (6 - 1) / 3 = 5 pi / 3
    assert R.cap_volume(r, 1.0) == pytest.approx(5.0 * math.pi / 3.0, rel=1e-15)
    # the disc integral int_{r-h}^{r} pi (r^2 - z^2) dz = pi (r^2 h - (r^3 - (r-h)^3) / 3)
    h = 0.7
    assert R.cap_volume(r, h) == pytest.approx(
        math.pi * (r * r * h - (r**3 - (r - h) ** 3) / 3.0), rel=1e-14)
    # below zero and beyond the diameter the cap is clipped to nothing / the sphere
    assert R.cap_volume(r, -1.0) == 0.0
    assert R.cap_volume(r, 5.0) == pytest.approx(sphere(r), rel=1e-15)


def test_lens_volume_closed_form():
    # equal spheres, by hand: r = 1, d = 1 gives pi * 5 * 1 / 12
    assert R.lens_volume(1.0, 1.0, 1.0) == pytest.approx(5.0 * math.pi / 12.0, rel=1e-14)
    for d in (0.1, 0.9, 1.5, 1.99):
        assert R.lens_volume(d, 1.0, 1.0) == pytest.approx(lens_equal(1.0, d), rel=1e-12)
    # unequal spheres: the lens is two caps, of heights h1 (of sphere 1) and h2
    r1, r2, d = 1.0, 0.6, 1.2
    h1 = (r2 - r1 + d) * (r2 + r1 - d) / (2 * d)
    h2 = (r1 - r2 + d) * (r1 + r2 - d) / (2 * d)
    assert R.lens_volume(d, r1, r2) == pytest.approx(cap(r1, h1) + cap(r2, h2), rel=1e-12)
    # apart or touching: nothing; one inside the other: the smaller sphere
    assert R.lens_volume(1.6, r1, r2) == 0.0
    assert R.lens_volume(2.5, r1, r2) == 0.0
    assert R.lens_volume(0.3, r1, r2) == pytest.approx(sphere(r2), rel=1e-15)


def test_die_wall_cap_is_the_cap_beyond_the_side_plane():
    n, rd = 8, 0.011
    apothem = rd * math.cos(math.pi / n)
    h = 0.3 * RAD
    # a sphere at the middle of the first side (normal at pi/n) pokes h beyond it
    rho = apothem - RAD + h
    pos = np.array([[rho * math.cos(math.pi / n), rho * math.sin(math.pi / n), 0.0]])
    assert R.die_wall_caps(pos, np.array([RAD]), rd, n)[0] == pytest.approx(cap(RAD, h),
                                                                             rel=1e-12)
    # one inside, touching the side: nothing
    pos[0, :2] *= (apothem - RAD) / rho
    assert R.die_wall_caps(pos, np.array([RAD]), rd, n)[0] == pytest.approx(0.0, abs=1e-24)


def test_die_wall_cap_at_a_vertex_is_counted_once():
    # at a vertex of the 233-gon (0.001 mm tolerance) the two side planes are 1.5 degrees
    # apart: the sphere pokes equally through both, and what lies beyond them is one cap
    # (plus a sliver beyond the second plane only), not two
    n, rd, h = 233, 0.011, 0.3 * RAD
    apothem = rd * math.cos(math.pi / n)
    rho = (apothem - RAD + h) / math.cos(math.pi / n)  # on the ray through vertex 0
    got = R.die_wall_caps(np.array([[rho, 0.0, 0.0]]), np.array([RAD]), rd, n)[0]
    assert got == pytest.approx(cap(RAD, h), rel=1e-9)


# ---------------------------------------------------------------- porosity


def test_porosity_of_a_simple_cubic_lattice_is_one_minus_pi_over_six():
    # spheres 1e-9 apart (no contact), a box of n s per side: V_solid = n^3 (4/3) pi r^3
    n, s = 5, 2.0 * RAD * (1.0 + 1e-9)
    df = snap(lattice(n, s))
    got = R.porosity(df, area=(n * s) ** 2, z_bottom=0.0, z_top=n * s)
    assert got == pytest.approx(1.0 - math.pi / 6.0 / (1.0 + 1e-9) ** 3, rel=1e-12)
    assert got == pytest.approx(1.0 - math.pi / 6.0, abs=1e-8)
    assert R.count_contacts(df) == 0


def test_porosity_of_a_compressed_lattice_counts_each_overlap_once():
    # s = 1.8 r: every neighbour pair overlaps, no three spheres share a point
    # (that needs s < sqrt(2) r); the planes z = 0 and z = n s cut a cap of height
    # r - s/2 off every sphere of the bottom and top layers. The lattice's own
    # footprint is the area (the code clips only at the planes and, with ``die``,
    # at the die's side planes).
    n, s = 4, 1.8 * RAD
    df = snap(lattice(n, s))
    pairs = 3 * n * n * (n - 1)
    solid = n**3 * sphere(RAD) - pairs * lens_equal(RAD, s) - 2 * n * n * cap(RAD, RAD - s / 2)
    assert R.solid_volume(df, 0.0, n * s) == pytest.approx(solid, rel=1e-12)
    assert R.porosity(df, (n * s) ** 2, 0.0, n * s) == pytest.approx(
        1.0 - solid / (n * s) ** 3, rel=1e-12)
    # the summed volumes count every lens twice: the nominal porosity is lower
    assert R.nominal_porosity(R.sphere_volume(df), (n * s) ** 3) == pytest.approx(
        1.0 - n**3 * sphere(RAD) / (n * s) ** 3, rel=1e-12)


def test_porosity_in_the_die_subtracts_what_pokes_through_its_sides():
    # 24 sides, 11 mm; four spheres at the middles of four sides, poking h through,
    # one in the middle; planes z = 0 and 2r around them
    n, rd, h = 24, 0.011, 0.2 * RAD
    apothem = rd * math.cos(math.pi / n)
    rho = apothem - RAD + h
    ang = math.pi * (2 * np.array([0, 6, 12, 18]) + 1) / n
    pos = np.c_[rho * np.cos(ang), rho * np.sin(ang), np.full(4, RAD)]
    df = snap(np.vstack([pos, [0.0, 0.0, RAD]]))
    area = 0.5 * n * rd * rd * math.sin(2 * math.pi / n)
    solid = 5 * sphere(RAD) - 4 * cap(RAD, h)
    assert R.porosity(df, area, 0.0, 2 * RAD, (rd, n)) == pytest.approx(
        1.0 - solid / (area * 2 * RAD), rel=1e-12)
    assert R.porosity(df, area, 0.0, 2 * RAD) == pytest.approx(
        1.0 - 5 * sphere(RAD) / (area * 2 * RAD), rel=1e-12)


# ---------------------------------------------------------------- contacts


def test_contacts_and_eliminated_percent_of_a_compressed_lattice():
    n, s = 4, 1.9 * RAD
    pos = lattice(n, s)
    n1 = 3 * n * n * (n - 1)  # 144: n^2 (n - 1) neighbour pairs along each axis
    assert R.count_contacts(snap(pos)) == n1
    # lift the top layer by 0.2 r: its n^2 pairs with the layer below open (2.1 r apart)
    top = pos[:, 2] > (n - 1) * s
    lifted = pos.copy()
    lifted[top, 2] += 0.2 * RAD
    n2 = R.count_contacts(snap(lifted))
    assert n2 == n1 - n * n  # 128
    # by hand: 100 * 16 / 144 = 11.11 %, i.e. 100 / (3 (n - 1))
    assert R.eliminated_percent(n1, n2) == pytest.approx(100.0 / 9.0, rel=1e-15)
    # contacts gained count negative; none at the first instant: undefined
    assert R.eliminated_percent(n2, n1) == pytest.approx(-12.5, rel=1e-15)
    assert R.eliminated_percent(0, 3) is None


def test_contact_pairs_overlaps_are_the_geometric_overlaps():
    pos = np.array([[0.0, 0.0, 0.0], [1.9 * RAD, 0.0, 0.0], [0.0, 0.0, 2.5 * RAD]])
    pairs, overlap = R.contact_pairs(pos, np.full(3, RAD))
    assert pairs.tolist() == [[0, 1]]
    assert overlap[0] == pytest.approx(0.1 * RAD, rel=1e-12)


# ---------------------------------------------------------------- particles lost


def test_particles_lost_counts_missing_fallen_and_non_finite():
    n0 = 10
    z = np.full(7, RAD)
    z[1] = -2.0 * RAD - 1e-9  # fell off the lower punch: below the face minus one diameter
    z[2] = -2.0 * RAD + 1e-9  # just above that line: still there
    z[3] = np.nan  # non-finite
    final = snap(np.c_[np.zeros(7), np.zeros(7), z])
    # 3 rows absent (escaped and dropped / parked), 1 fallen, 1 NaN
    assert R.particles_lost(final, n0) == 5
    assert R.particles_lost(snap(np.c_[np.zeros(3), np.zeros(3), np.full(3, RAD)]), 3) == 0


# ---------------------------------------------------------------- the ejected compact


def test_compact_envelope_of_a_lattice_and_a_loose_sphere():
    n, s = 3, 1.8 * RAD
    pos = lattice(n, s, origin=(-1.5 * s, -1.5 * s, 0.0))  # centroid on the axis
    loose = np.array([[0.02, 0.0, RAD]])  # on the punch, far from the compact
    got = R.compact_envelope(snap(np.vstack([pos, loose])))
    assert got["compact_particles"] == n**3
    height = (n - 1) * s + 2 * RAD
    radius = math.sqrt(2.0) * (n - 1) * s / 2 + RAD  # the corner columns
    assert got["compact_height"] == pytest.approx(height, rel=1e-12)
    assert got["compact_radius"] == pytest.approx(radius, rel=1e-12)
    volume = math.pi * radius**2 * height
    solid = n**3 * sphere(RAD) - 3 * n * n * (n - 1) * lens_equal(RAD, s)
    assert got["porosity_compact"] == pytest.approx(1.0 - solid / volume, rel=1e-12)
    assert got["porosity_nominal_compact"] == pytest.approx(
        1.0 - n**3 * sphere(RAD) / volume, rel=1e-12)


def test_compact_envelope_of_nothing_and_of_one_sphere():
    assert set(R.compact_envelope(snap(np.empty((0, 3)))).values()) == {None}
    one = R.compact_envelope(snap([[0.003, 0.0, RAD]]))
    assert one["compact_particles"] == 1
    assert (one["compact_height"], one["compact_radius"]) == (2 * RAD, RAD)
    # a sphere in its circumscribed cylinder: 1 - (4/3 pi r^3) / (pi r^2 2r) = 1/3
    assert one["porosity_compact"] == pytest.approx(1.0 / 3.0, rel=1e-12)


# ---------------------------------------------------------------- measure, end to end


def _job(tmp_path, n: int, s: float):
    """A job directory with raw output built by hand: an n^3 lattice in a 1 m 4-gon die."""
    jobdir = tmp_path / "job"
    raw = jobdir / R.RAW_DIR
    raw.mkdir(parents=True)
    gap, retraction = n * s, 2 * n * s
    schedule = [{"name": "settling", "start": 0.0, "end": 0.1, "punch_velocity": 0.0},
                {"name": "compaction", "start": 0.1, "end": 0.2, "punch_velocity": -0.1},
                {"name": "retraction", "start": 0.2, "end": 0.3, "punch_velocity": 0.1},
                {"name": "rest", "start": 0.3, "end": 0.4, "punch_velocity": 0.0}]
    setup = {"job_id": "0123456789abcdef",
             "spec": {"simulator": "yade", "law": "linear", "friction_cap": "hertz",
                      "geometry": {"die_diameter": 2.0}, "timestep": 1e-6,
                      "materials": {"material1": {"density": 1000.0, "young": 2.5e8,
                                                  "poisson": 0.25},
                                    "wall": {"density": 8000.0, "young": 2e8,
                                             "poisson": 0.25}},
                      "wall_material": "wall",
                      "interactions": {"restitution": 0.2, "cohesion_energy_density": 3e6},
                      "process": {"compaction_gap": gap, "retraction_gap": retraction}},
             "derived": {"schedule": schedule, "cross_section_area": (n * s) ** 2,
                         "n_particles": n**3 + 2, "n_segments": 4,
                         "factory_solid_fraction": 0.25, "rayleigh_time": 1e-5,
                         "solid_volume": n**3 * sphere(RAD),
                         "mass_fractions": {"material1": 1.0}}}
    t = np.arange(0.0, 0.401, 0.01)
    ts = pd.DataFrame({c: 0.0 for c in TIMESERIES_COLUMNS}, index=range(len(t)))
    ts["time"] = t
    ts["punch_z"] = 3 * n * s
    ts["punch_force"] = np.where(np.isclose(t, 0.2), 100.0, 1.0)
    ts["kinetic_energy"] = ts["kinetic_energy_translational"] = 1e-9
    ts["n_particles"] = n**3 + 2
    ts.to_csv(raw / R.RAW_TIMESERIES, index=False)
    (jobdir / "particles.txt").write_text("".join(
        f"{k} {RAD} 1000.0 material1 0 0 0\n" for k in range(1, n**3 + 3)))
    pos = lattice(n, s)
    for name in SNAPSHOTS:
        p = pos.copy()
        if name == "removal_t2":
            p[p[:, 2] > (n - 1) * s, 2] += 0.2 * RAD
        df = snap(p)
        if name == "final":
            df = snap(np.vstack([p, [[0.1, 0.0, -3 * RAD]]]))  # one fell; one escaped
        df.to_csv(R.snapshot_path(jobdir, name), index=False)
    return jobdir, setup


def test_measure_reports_the_hand_counted_metrics(tmp_path):
    n, s = 4, 1.9 * RAD
    jobdir, setup = _job(tmp_path, n, s)
    res = R.measure(jobdir, setup, {"simulator_version": "x", "wall_time": 2.0, "n_steps": 10})
    assert set(R.RESULT_KEYS) <= set(res)
    assert res["max_punch_force"] == 100.0 and res["max_punch_force_time"] == pytest.approx(0.2)
    assert (res["contacts_t1"], res["contacts_t2"]) == (144, 128)
    assert res["eliminated_contacts_percent"] == pytest.approx(100.0 / 9.0)
    assert res["particles_lost"] == 2
    lens = 3 * n * n * (n - 1) * lens_equal(RAD, s)
    caps = 2 * n * n * cap(RAD, RAD - s / 2)  # the planes z = 0 and z = n s = the punch gap
    box = (n * s) ** 3
    assert res["porosity_final"] == pytest.approx(1 - (n**3 * sphere(RAD) - lens - caps) / box)
    top = (n - 0.5) * s + RAD  # the bed top: the highest sphere top, no cap there
    assert res["porosity_initial"] == pytest.approx(
        1 - (n**3 * sphere(RAD) - lens - n * n * cap(RAD, RAD - s / 2)) / ((n * s) ** 2 * top))
    assert res["porosity_nominal_final"] == pytest.approx(1 - n**3 * sphere(RAD) / box)
    assert res["porosity_nominal_retraction"] == pytest.approx(
        1 - n**3 * sphere(RAD) / (2 * box))
    assert res["porosity_nominal_initial"] == pytest.approx(
        1 - n**3 * sphere(RAD) / ((n * s) ** 2 * top))
    assert res["porosity_factory"] == pytest.approx(0.75)
    # the lattice at maximum compaction limits the timestep (measure.results.limit)
    assert 0.0 < res["timestep_limit"] <= res["timestep_limit_modal"] * 1.01
    assert res["timestep_limit_ratio"] == pytest.approx(1e-6 / res["timestep_limit"])
    assert res["compact_particles"] == n**3
    assert res["compact_height"] == pytest.approx((n - 1) * s + 2 * RAD)
    stored = json.loads((jobdir / R.RESULTS_FILE).read_text())
    assert stored["porosity_compact"] == res["porosity_compact"]
    assert "record_sha256" in stored
