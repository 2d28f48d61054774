"""Re-measuring finished jobs from their raw output (comparison.measure.remeasure)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from conftest import STUDY
from test_metrics import RAD, lattice, snap

from comparison import integrity
from comparison import jobs as J
from comparison.config.study import load_study
from comparison.formats import SNAPSHOTS, TIMESERIES_COLUMNS
from comparison.measure import remeasure, results
from comparison.simulators import git_commit


@pytest.fixture
def finished(tmp_path):
    """A prepared job (setup 17, MP, linear, YADE, seed 1) with hand-built raw output,
    measured once as a backend does."""
    study = load_study(STUDY)
    sel = J.select(J.expand(study), setup=[17], psd=["MP"], law=["linear"], simulator=["yade"],
                   seed=[1])
    ((job, d, _),) = list(J.prepare(sel, tmp_path))
    setup = json.loads((d / "setup.json").read_text())
    raw = d / results.RAW_DIR
    raw.mkdir()
    t = np.round(np.arange(0.0, setup["derived"]["simulated_time"] + 1e-9, 0.001), 12)
    ts = pd.DataFrame({c: 0.0 for c in TIMESERIES_COLUMNS}, index=range(len(t)))
    ts["time"] = t
    ts["punch_z"] = 0.02
    ts["punch_force"] = 1.0
    ts["n_particles"] = setup["derived"]["n_particles"]
    ts.to_csv(raw / results.RAW_TIMESERIES, index=False)
    for name in SNAPSHOTS:
        snap(lattice(4, 1.9 * RAD)).to_csv(results.snapshot_path(d, name), index=False)
    info = {"simulator_version": "2023.02a", "wall_time": 3.0, "n_steps": 100,
            "setup_hash": job.job_id, "mode": "full", "host": "here"}
    first = results.measure(d, setup, info)
    return d, first


def test_remeasure_keeps_the_run_and_recomputes_the_metrics(finished):
    d, first = finished
    # the raw output changes (as if the metric code had): the lattice is lifted by 1 mm
    for name in SNAPSHOTS:
        path = results.snapshot_path(d, name)
        df = pd.read_csv(path)
        df["z"] += 0.001
        df.to_csv(path, index=False)
    again = remeasure.remeasure(d)
    assert again is not None
    for key in ("simulator_version", "wall_time", "n_steps", "setup_hash", "mode", "host"):
        assert again[key] == first[key], key
    assert again["porosity_final"] != first["porosity_final"]  # the lattice moved
    assert again["contacts_t1"] == first["contacts_t1"] == 144
    assert integrity.verify_results(d)["record_sha256"] == again["record_sha256"]
    assert again["remeasured_by"] == git_commit() and "remeasured_by" not in first
    # unchanged raw output: the same record
    assert remeasure.remeasure(d) == again


def test_remeasure_leaves_failed_and_refuses_tampered_jobs(finished, capsys):
    d, _ = finished
    res = json.loads((d / results.RESULTS_FILE).read_text())
    res["porosity_final"] = 0.5  # edited after the run: the digest no longer matches
    (d / results.RESULTS_FILE).write_text(json.dumps(res))
    with pytest.raises(integrity.TamperedJob):
        remeasure.remeasure(d)
    (d / results.RESULTS_FILE).write_text(json.dumps({"status": "failed"}))
    assert remeasure.remeasure(d) is None
    assert remeasure.main([str(d.parent)]) == 0
    assert "0 finished jobs re-measured" in capsys.readouterr().out
