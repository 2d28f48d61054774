"""The quasi-static check of the diametral test: a metric's change per halving of the
platen speed, fitted over seeds (comparison.measure.quasistatic)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from comparison.measure import quasistatic as Q

SPEEDS = np.repeat([0.02, 0.01, 0.005, 0.0025], 3)


def test_a_metric_that_does_not_move_is_quasi_static():
    noise = np.tile([-0.005, 0.0, 0.005], 4)  # +-0.5 % at every speed
    got = Q.per_halving(SPEEDS, 1.0 + noise)
    assert got["verdict"] == "quasi-static" and got["n"] == 12 and got["speeds"] == 4
    assert got["change_percent"] == pytest.approx(0.0, abs=1e-9)
    assert -Q.MARGIN_PERCENT < got["ci_low"] < 0 < got["ci_high"] < Q.MARGIN_PERCENT


def test_a_metric_that_grows_5_percent_per_halving_is_speed_dependent():
    halvings = -np.log2(SPEEDS / 0.02)
    got = Q.per_halving(SPEEDS, 1.0 + 0.05 * halvings)
    assert got["verdict"] == "speed-dependent"
    mean = np.mean(1.0 + 0.05 * halvings)
    assert got["change_percent"] == pytest.approx(100 * 0.05 / mean)


def test_chaos_larger_than_the_margin_shows_nothing():
    noise = np.tile([-0.1, 0.0, 0.1], 4)
    assert Q.per_halving(SPEEDS, 1.0 + noise)["verdict"] == "not shown"
    assert Q.per_halving(np.full(6, 0.01), np.ones(6))["verdict"] == "not shown"  # one speed


def test_jobs_and_table_from_campaign_directories(tmp_path):
    for k, (v, f) in enumerate([(0.02, 1.0), (0.01, 1.0), (0.005, 1.0), (0.01, None)]):
        job = tmp_path / f"job{k}"
        job.mkdir()
        spec = {"psd_name": "MP", "law": "sjkr2", "simulator": "liggghts", "seed": k,
                "process": {"strength": {"platen_speed": v}}}
        (job / "setup.json").write_text(json.dumps({"spec": spec}))
        (job / "results.json").write_text(json.dumps(
            {"status": "ok", "strength_peak_force": f, "strength_plateau_force": f,
             "strength_peak_force_raw": f}))
    frame = Q.jobs([tmp_path])
    assert sorted(frame["platen_speed"]) == [0.005, 0.01, 0.02]  # the one without F left out
    tab = Q.table(frame).set_index("metric")
    assert tab.loc["plateau force", "verdict"] == "quasi-static"
    assert Q.main([str(tmp_path)]) == 0
