"""The stability criterion (comparison.measure.stability) on constructed series and real runs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import TINY_CAMPAIGN_MARKS, retimed
from tiny import tiny_study

from comparison import jobs
from comparison.backends import run_job
from comparison.campaigns.aggregate import job_table
from comparison.config.study import load_study
from comparison.measure import results, stability

MASS = 9.2e-3  # kg: the MP bed
TAU = 2.13e-5  # s: its Rayleigh time
SAVE = 1e-3  # s
V = 0.1  # m/s


def compaction_series(v: float | np.ndarray = V, gap0: float = 0.025, gap1: float = 0.008,
                      touch: float = 0.019) -> dict[str, np.ndarray]:
    """A compaction at punch speed ``v`` (a number or one per row): time, gap, force.

    The bed is touched at ``touch`` and the force grows like a power of the strain, up
    to ~4 kN at ``gap1`` (the MP bed's numbers).
    """
    if np.isscalar(v):
        n = round((gap0 - gap1) / v / SAVE) + 1
        speed = np.full(n, float(v))
    else:
        speed = np.asarray(v, float)
    time = SAVE * np.arange(len(speed))
    gap = gap0 - np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * SAVE)])
    strain = np.clip((touch - gap) / (touch - gap1), 0.0, None)
    force = 4000.0 * strain**4
    return {"time": time, "gap": gap, "force": force, "speed": speed}


def quiet_energy(s: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
    """A stable bed's kinetic energy: the bulk motion with log-normal noise (x2)."""
    bulk = 0.5 * MASS * s["speed"] ** 2 / 3.0
    return bulk * np.exp(rng.normal(0.0, 0.7, len(bulk)))


def judge(s: dict[str, np.ndarray], e: np.ndarray, rot: np.ndarray | None = None,
          compaction: np.ndarray | None = None) -> stability.Stability:
    return stability.assess(s["time"], s["gap"], s["force"], e, rot, mass=MASS, tau=TAU,
                            compaction=compaction)


def test_quiet_compaction_is_stable():
    s = compaction_series()
    for seed in range(20):
        e = quiet_energy(s, np.random.default_rng(seed))
        v = judge(s, e, 0.1 * e)
        assert v.stable is True, (seed, v)
        assert v.instability_gap is None
        assert v.peak_kinetic_energy == pytest.approx(e.max())
        assert v.peak_kinetic_energy_rotational == pytest.approx(0.1 * e.max())
        assert v.max_energy_growth < stability.GROWTH


@pytest.mark.parametrize("onset_gap", [0.0125, 0.0105, 0.0090])
def test_exponential_growth_is_flagged_where_it_starts(onset_gap):
    s = compaction_series()
    e = quiet_energy(s, np.random.default_rng(1))
    t0 = float(np.interp(-onset_gap, -s["gap"], s["time"]))
    grow = s["time"] > t0
    e = e + np.where(grow, e[0] * np.exp(np.clip((s["time"] - t0) / 2e-3, 0, 50)) - e[0], 0.0)
    rot = np.where(grow, 0.9 * e, 0.1 * e)
    v = judge(s, e, rot)
    assert v.stable is False
    # the growth leaves the noise band within a few e-folding times (2 ms = 0.2 mm)
    assert v.instability_gap == pytest.approx(onset_gap, abs=0.6e-3)
    assert v.instability_gap >= onset_gap - 0.6e-3
    assert v.rotational_share_at_peak == pytest.approx(0.9)
    assert v.max_energy_growth > stability.GROWTH


def test_settling_pour_with_decaying_energy_is_stable():
    """A pour (punch at rest, energy decaying) that still moves when compaction starts."""
    settle = 50
    s = compaction_series()
    n = len(s["time"])
    time = SAVE * np.arange(settle + n)
    gap = np.concatenate([np.full(settle, s["gap"][0]), s["gap"]])
    force = np.concatenate([np.zeros(settle), s["force"]])
    e_pour = 0.05 * np.exp(-time / 0.05)  # the bed lands and calms down, slowly
    e = e_pour + np.concatenate([np.zeros(settle), quiet_energy(s, np.random.default_rng(3))])
    stage = np.arange(settle + n) >= settle
    series = {"time": time, "gap": gap, "force": force}
    v = judge(series, e, 0.3 * e, compaction=stage)
    assert v.stable is True, v
    # the bed is loaded while still far above the punch's reference: a threshold on
    # eta alone would flag it
    ref = stability.reference_energy(np.full(settle + n, V), force, MASS, TAU)
    loaded = force * V * TAU >= stability.LOADED * 0.5 * MASS * V**2
    first_loaded = int(np.flatnonzero(stage & loaded)[0])
    assert e[first_loaded] > 10.0 * ref[first_loaded]
    assert v.max_energy_ratio > 10.0
    assert judge(series, e, None, compaction=np.zeros(settle + n, bool)).stable is None


def test_energy_following_the_punch_speed_is_stable():
    """The punch accelerates x30 (0.01 -> 0.3 m/s): E grows x900 like v^2, with a cause."""
    n = 300
    speed = np.geomspace(0.01, 0.3, n)
    s = compaction_series(speed, gap0=0.025, gap1=0.025 - float(np.trapezoid(speed, dx=SAVE)))
    e = 0.5 * MASS * speed**2 / 3.0 * (1.0 + 0.3 * np.sin(np.arange(n)))
    v = judge(s, e)
    assert e[-1] > 500 * e[0]
    assert v.stable is True, v
    assert v.rotational_share_at_peak is None  # no rotational part given


def test_bursts_and_negligible_growth_are_not_flagged():
    s = compaction_series()
    e = quiet_energy(s, np.random.default_rng(5))
    loaded = np.flatnonzero(s["force"] * V * TAU >= stability.LOADED * 0.5 * MASS * V**2)
    burst = e.copy()
    for i in loaded[5::12]:  # one-row rearrangement bursts x100
        burst[i] *= 100.0
    assert judge(s, burst).stable is True
    small = e.copy()  # sustained x20 growth, but to a negligible level
    ref = stability.reference_energy(s["speed"], s["force"], MASS, TAU)
    late = s["gap"] < 0.010
    small[late] = 0.5 * stability.ETA_MIN * ref[late]
    assert judge(s, small).stable is True
    small[late] = 2.0 * stability.ETA_MIN * ref[late]
    assert judge(s, small).stable is False


def test_a_bed_blowing_apart_in_one_row_is_flagged():
    """Before the punch loads the bed: one row x1e4, then the energy leaves with particles."""
    s = compaction_series()
    e = quiet_energy(s, np.random.default_rng(4))
    i = int(np.flatnonzero(s["gap"] < 0.0175)[0])  # unloaded still: F v tau < 1/2 M v^2
    assert s["force"][i] * V * TAU < 0.5 * MASS * V**2
    e[i] = 1e4 * 0.5 * MASS * V**2
    e[i + 1:] = e[i] * np.exp(-np.arange(1, len(e) - i))  # decays: particles are lost
    v = judge(s, e)
    assert v.stable is False
    assert v.instability_gap == pytest.approx(s["gap"][i - 1], abs=1e-9)
    burst = quiet_energy(s, np.random.default_rng(4))  # a burst x50 at first contact: stable
    burst[i] = 0.5 * stability.ETA_EXPLODE * 0.5 * MASS * V**2
    assert judge(s, burst).stable is True


def test_old_raw_timeseries_without_stages_or_parts():
    """The raw series (punch_z, no stage, no energy parts) gives the same verdict."""
    s = compaction_series()
    settle = 20
    e = quiet_energy(s, np.random.default_rng(2))
    e[-30:] *= np.exp(np.arange(30) / 3.0)
    raw = pd.DataFrame({
        "time": SAVE * np.arange(settle + len(e)),
        "punch_z": np.concatenate([np.full(settle, 0.025), s["gap"]]),
        "punch_force": np.concatenate([np.zeros(settle), s["force"]]),
        "kinetic_energy": np.concatenate([np.full(settle, 1e-9), e]),
    })
    end = raw["time"].iloc[-1]
    setup = {"spec": {"materials": {"m": {"density": 3400.0}}},
             "derived": {"solid_volume": MASS / 3400.0, "mass_fractions": {"m": 1.0},
                         "rayleigh_time": TAU,
                         "schedule": [{"name": "settling", "start": 0.0, "end": SAVE * settle},
                                      {"name": "compaction", "start": SAVE * settle,
                                       "end": end}]}}
    assert stability.bed_mass(setup) == pytest.approx(MASS)
    v = stability.of_timeseries(raw, setup)
    assert v.stable is False and v.peak_kinetic_energy_rotational is None
    staged = raw.rename(columns={"punch_z": "punch_gap"}).assign(
        stage=["settling"] * settle + ["compaction"] * len(e))
    assert stability.of_timeseries(staged, setup) == v


# ------------------------------------------------------------------ real runs


SIMULATORS = [pytest.param("liggghts", marks=pytest.mark.liggghts),
              pytest.param("yade", marks=pytest.mark.yade)]


@pytest.fixture(scope="module")
def tiny_jobs(tmp_path_factory) -> dict[str, Path]:
    """The tiny study's setup-17 linear job of each simulator: {simulator: job dir}."""
    root = tmp_path_factory.mktemp("stab")
    study = load_study(tiny_study(root))
    sel = jobs.select(jobs.expand(study), setup=[17], law=["linear"], seed=[1])
    return {job.simulator: d for job, d, _ in jobs.prepare(sel, root / "jobs")}


@pytest.mark.parametrize("simulator", [pytest.param(sim, marks=TINY_CAMPAIGN_MARKS)
                                       for sim in ("liggghts", "yade")])
def test_real_tiny_run_records_stability_and_collect_re_evaluates(tiny_campaign, simulator,
                                                                  tmp_path):
    """The tiny study's setup-17 linear job, run by the shared tiny campaign (a copy)."""
    camp = tmp_path / "camp"
    shared = tiny_campaign.job(simulator, "linear", 1)
    jobdir = camp / shared.name
    shutil.copytree(shared, jobdir)
    res = json.loads((jobdir / results.RESULTS_FILE).read_text())  # what run_job returned
    assert res["status"] == "ok", res["failure_reason"]
    for key in stability.RESULT_KEYS:
        assert key in res
    assert res["stable"] is True and res["instability_gap"] is None
    assert res["max_energy_ratio"] < 0.5  # measured: 0.11 (YADE), 0.25 (LIGGGHTS)
    assert res["peak_kinetic_energy"] > res["peak_kinetic_energy_rotational"] > 0
    # a results.json written before the keys existed: collect evaluates the timeseries
    stored = json.loads((jobdir / results.RESULTS_FILE).read_text())
    old = {k: v for k, v in stored.items() if k not in stability.RESULT_KEYS}
    (jobdir / results.RESULTS_FILE).write_text(json.dumps(old))
    row = job_table(camp).iloc[0]
    assert bool(row["stable"]) is True
    assert row["peak_kinetic_energy"] == pytest.approx(res["peak_kinetic_energy"], rel=1e-12)


#: A timestep at which the tiny bed spins up in each code: setup 6's MP timestep, 6.25e-6 s
#: (29 % Rayleigh), in both. YADE (the compiled pass) measured: 5e-4/84 s = 5.95e-6 s not
#: flagged, 6.25e-6 and 5e-4/78 s = 6.41e-6 s flagged, 5e-4/74 s = 6.76e-6 s loses a
#: particle (with the per-contact callback 6.76e-6 s was flagged and 6.25e-6 s at the edge).
COARSE_DT = {"liggghts": 6.25e-6, "yade": 6.25e-6}


@pytest.mark.parametrize("simulator", SIMULATORS)
def test_real_tiny_run_at_setup_6_timestep_is_flagged(tiny_jobs, simulator, tmp_path):
    """A timestep near setup 6's (``COARSE_DT``): the tiny bed spins up and is flagged."""
    jobdir = tmp_path / "coarse"
    shutil.copytree(tiny_jobs[simulator], jobdir)
    setup = retimed(json.loads((jobdir / "setup.json").read_text()), COARSE_DT[simulator])
    (jobdir / "setup.json").write_text(json.dumps(setup))
    res = run_job(jobdir)
    assert res["status"] == "ok", res["failure_reason"]  # finishes: no NaN, no escape
    assert res["stable"] is False
    gaps = setup["spec"]["process"]["compaction_gap"], setup["spec"]["geometry"]["initial_gap"]
    assert gaps[0] <= res["instability_gap"] < gaps[1]
    assert res["max_energy_ratio"] > stability.ETA_MAX
    assert res["rotational_share_at_peak"] > 0.3


@pytest.mark.liggghts
def test_failed_run_keeps_its_stability(tiny_jobs, tmp_path):
    """dt = 1e-5 s: the tiny bed blows apart and loses particles; the failure says why and
    results.json still records the instability."""
    jobdir = tmp_path / "blown"
    shutil.copytree(tiny_jobs["liggghts"], jobdir)
    setup = retimed(json.loads((jobdir / "setup.json").read_text()), 1e-5)
    (jobdir / "setup.json").write_text(json.dumps(setup))
    res = run_job(jobdir)
    assert res["status"] == "failed" and "escaped" in res["failure_reason"]
    assert res["stable"] is False
    assert res["peak_kinetic_energy"] > 1.0  # J: measured 5.8
