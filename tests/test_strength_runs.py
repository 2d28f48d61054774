"""The diametral (Brazilian) test run for real in both codes on a tiny compact.

The tiny study (``tests/tiny.py``: 24 spheres of 2.1 mm in an 8 mm die) with
``process.strength``: after the rest the platens close at 0.05 m/s each; the test
ends when the platen force has fallen to half its peak, or at 20 % strain (at most
10 000 steps of 2 us). Each code runs its job once (a module fixture, about 30 s in
YADE and 2 s in LIGGGHTS); the tests check the raw output against the stop rule and
the metrics against the particles.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
from tiny import tiny_study

from comparison.backends import run_job
from comparison.config.study import load_study
from comparison.inputs.strength import END_REASONS, StrengthPlan, strength_end
from comparison.jobs import expand, prepare
from comparison.measure.results import strength as M
from comparison.measure.results.raw import read_snapshot


def _prepared(tmp_path_factory: pytest.TempPathFactory, simulator: str) -> Path:
    root = tmp_path_factory.mktemp(f"strength_{simulator}")
    path = tiny_study(root, [("  contact_times: [0.002, 0.01]",
                              "  contact_times: [0.002, 0.01]\n"
                              "  strength: {platen_speed: 0.05}")])
    job = next(j for j in expand(load_study(path)) if j.simulator == simulator
               and j.law == "sjkr2" and j.seed == 1 and j.setup.id == 17)
    (_, jobdir, _), = prepare([job], root / "out")
    return jobdir


@pytest.fixture(scope="module")
def liggghts_run(tmp_path_factory):
    d = _prepared(tmp_path_factory, "liggghts")
    return d, run_job(d)


@pytest.fixture(scope="module")
def yade_run(tmp_path_factory):
    d = _prepared(tmp_path_factory, "yade")
    return d, run_job(d)


def check_test(jobdir: Path, res: dict) -> None:
    """What both codes must give: the stop rule, the curve, the metrics."""
    assert res["status"] == "ok", res["failure_reason"]
    setup = json.loads((jobdir / "setup.json").read_text())
    test = StrengthPlan.from_dict(setup["derived"]["strength"])
    record = json.loads((jobdir / "raw" / "strength.json").read_text())
    assert record["reason"] in END_REASONS
    ts = pd.read_csv(jobdir / "timeseries.csv")
    rows = ts[ts["stage"] == "strength"]
    assert len(rows) > 5
    # the platens stand still until the test, then close at twice the platen speed
    before = ts[ts["time"] < record["start_time"] - 1e-9]
    assert before["platen_gap"].to_numpy() == pytest.approx(test.gap0, abs=1e-9)
    # nothing touches them while the die stands (after its removal a loose sphere may)
    rest = next(s["start"] for s in setup["derived"]["schedule"] if s["name"] == "rest")
    assert (before.loc[before["time"] < rest - 1e-9, "platen_force"].abs() < 1e-12).all()
    closing = -(rows["platen_gap"].diff().dropna() / rows["time"].diff().dropna())
    assert closing.to_numpy() == pytest.approx(2 * test.platen_speed, rel=1e-5)
    assert rows["time"].iloc[-1] == pytest.approx(record["end_time"], abs=1e-12)
    # the stop rule on the saved rows gives the step the run ended at
    dt = float(setup["spec"]["timestep"])
    every = round(float(setup["spec"]["process"]["save_interval"]) / dt)
    force = {round(t / dt): f for t, f in zip(ts["time"], ts["platen_force"], strict=True)}
    assert strength_end(test, record["start_step"], every, force)[:2] == (
        record["end_step"], record["reason"])
    # the metrics
    assert res["strength_peak_force_raw"] == pytest.approx(rows["platen_force"].max())
    # the test's rows as the metric takes them: from the stage's start on
    curve = M.force_curve(ts[ts["time"] >= record["start_time"] - 1e-9])
    assert res["strength_peak_force"] == pytest.approx(M.smoothed_force(curve).max())
    assert 0 < res["strength_peak_force"] <= res["strength_peak_force_raw"]
    final = read_snapshot(jobdir / "raw" / "snapshot_final.csv")
    d, t = M.compact_size(final)
    assert (res["strength_diameter"], res["strength_thickness"]) == pytest.approx((d, t))
    assert res["tensile_strength"] == pytest.approx(
        2 * res["strength_peak_force"] / (math.pi * d * t))
    assert 0 <= res["strength_contacts_broken_peak"] <= res["strength_contacts_start"]
    assert 0 <= res["strength_contacts_broken_end"] <= res["strength_contacts_start"]
    assert sum(res["strength_fragment_sizes"]) == 24
    assert res["strength_fragments"] == len(res["strength_fragment_sizes"])
    assert res["strength_weight"] == pytest.approx(
        sum(9.81 * 3500 * 4 / 3 * math.pi * 0.00105**3 for _ in range(24)), rel=0.1)


@pytest.mark.liggghts
def test_liggghts_runs_the_diametral_test(liggghts_run):
    check_test(*liggghts_run)


@pytest.mark.yade
def test_yade_runs_the_diametral_test(yade_run):
    check_test(*yade_run)


@pytest.mark.liggghts
def test_converge_reruns_the_test_at_half_the_timestep(liggghts_run, tmp_path):
    from comparison.diagnostics import converge as C

    jobdir, _ = liggghts_run
    record = C.converge(jobdir, 2, out=tmp_path / "conv")
    rows = {r["metric"]: r for r in record["metrics"]}
    for metric in ("strength_peak_force", "tensile_strength", "strength_peak_displacement",
                   "strength_stable"):
        assert metric in rows
        assert all(v is not None for v in rows[metric]["values"]), metric
    fine = record["levels"][1]
    assert fine["status"] == "ok", fine["failure_reason"]
    res = json.loads((Path(fine["dir"]) / "results.json").read_text())
    assert res["tensile_strength"] > 0
