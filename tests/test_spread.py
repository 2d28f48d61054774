"""``cohesion-study spread`` (:mod:`comparison.diagnostics.spread`): a job's own spread.

Pure parts directly; then real runs: the tiny campaign's LIGGGHTS linear job (a shared
settled bed) rerun twice with one particle moved by 1e-12 m, against the YADE job of
the same bed. The campaign itself is left as it was (the runs go to their own --out).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny import tiny_study

from comparison import jobs as J
from comparison import targets
from comparison.backends import RunOptions, load_setup, run_job
from comparison.cli import main as cli
from comparison.config.study import load_study
from comparison.diagnostics import spread as S
from comparison.layout import SETTLED_FILE


def test_perturbed_ids_are_spread_over_the_bed():
    assert S.perturbed_ids(list(range(1, 25)), 2) == [9, 17]
    ids = S.perturbed_ids([5, 3, 9, 1], 3)
    assert ids == [3, 5, 9] and len(set(S.perturbed_ids(list(range(556)), 8))) == 8


def test_perturb_moves_one_particle_by_a_picometre():
    state = pd.DataFrame({"id": [1, 2, 3], "x": [0.01, 0.02, 0.03], "y": [0.0] * 3})
    moved = S.perturb(state, 2)
    assert moved["x"].tolist() == [0.01, 0.02 + S.DISPLACEMENT, 0.03]
    assert state["x"].tolist() == [0.01, 0.02, 0.03]  # a copy
    with pytest.raises(ValueError, match="not once"):
        S.perturb(state, 7)


def test_summary_and_against():
    runs = pd.DataFrame({m: [1.0, 2.0, 3.0] for m in S.METRICS})
    runs["max_punch_force"] = [3900.0, 4000.0, 4100.0]
    stats = S.summary(runs)
    assert stats["max_punch_force"]["mean"] == 4000.0
    assert stats["max_punch_force"]["sd"] == pytest.approx(100.0)
    assert stats["eliminated_contacts_percent"]["values"] == [1.0, 2.0, 3.0]
    cmp = S.against(stats, {"max_punch_force": 4070.0, "eliminated_contacts_percent": 2.6,
                            "porosity_final": None})
    assert cmp["max_punch_force"]["within"]  # +1.75 % of 4000
    assert cmp["max_punch_force"]["in_sd"] == pytest.approx(0.7)
    assert not cmp["eliminated_contacts_percent"]["within"]  # +0.6 points
    assert cmp["porosity_final"]["within"] is None
    assert not S.against(stats, {"max_punch_force": 4090.0})["max_punch_force"]["within"]


def test_a_job_without_a_settled_bed_is_refused(tmp_path, capsys):
    path = tiny_study(tmp_path)  # per-simulator creation, cohesion from creation on
    jobs = J.select(J.expand(load_study(path)), setup=[17], seed=[1], law=["linear"],
                    simulator=["liggghts"])
    [(_, job, _)] = list(J.prepare(jobs, tmp_path / "jobs"))
    assert cli(["spread", str(job)]) == 2
    assert "no settled bed to perturb" in capsys.readouterr().err
    assert cli(["spread", str(job), "--runs", "1"]) == 2
    assert "--runs must be at least 2" in capsys.readouterr().err
    assert not (tmp_path / "jobs" / S.SPREAD_DIR).exists()


@pytest.fixture(scope="module")
def shared(tmp_path_factory) -> dict[str, Path]:
    """The tiny study with a shared bed (settled in LIGGGHTS), setup 17, linear, seed 1,
    both codes run: {simulator: job dir}."""
    root = tmp_path_factory.mktemp("spread_shared")
    path = tiny_study(root, [("creation: per-simulator", "creation: shared")])
    jobs = J.select(J.expand(load_study(path)), setup=[17], seed=[1], law=["linear"])
    out = {}
    for job, d, _ in J.prepare(jobs, root / "jobs"):
        res = run_job(d, RunOptions())
        assert res["status"] == "ok", res.get("failure_reason")
        out[job.simulator] = d
    return out


@pytest.mark.yade
@pytest.mark.liggghts
def test_spread_of_a_tiny_job_against_the_other_code(shared, tmp_path):
    job, other = shared["liggghts"], shared["yade"]
    out = tmp_path / "spread"
    code = cli(["spread", str(job), "--runs", "2", "--against", str(other), "--out", str(out)])
    report = json.loads((out / S.SPREAD_JSON).read_text())
    assert code == (0 if report["passed"] else 1)
    assert report["finished"] == 3 and report["runs"] == 2
    table = pd.read_csv(out / S.SPREAD_CSV)
    assert table["run"].astype(str).tolist() == ["original", "1", "2"]
    assert (table["status"] == "ok").all()
    force = report["metrics"]["max_punch_force"]
    assert force["n"] == 3 and force["sd"] is not None
    assert force["min"] <= force["mean"] <= force["max"]
    # each run's bed is the original with its one particle moved by 1e-12 m along x
    settle_dir = S.settled_start(job, load_setup(job))
    original = pd.read_csv(settle_dir / "raw" / SETTLED_FILE).set_index("id")
    for k, pid in zip((1, 2), table["moved"].iloc[1:].astype(int), strict=True):
        bed = out / str(k) / settle_dir.parent.name / settle_dir.name / "raw" / SETTLED_FILE
        moved = pd.read_csv(bed).set_index("id")
        dx = (moved["x"] - original.loc[moved.index, "x"]).to_numpy()
        assert np.count_nonzero(dx) == 1 and moved.loc[pid, "x"] != original.loc[pid, "x"]
        assert dx.max() == pytest.approx(S.DISPLACEMENT, rel=1e-3)
    against = report["against"]
    assert against["simulator"] == "yade" and set(against["metrics"]) == set(targets.BULK)
    assert all(isinstance(c["within"], bool) for c in against["metrics"].values())
    # a second call keeps the finished runs (nothing is simulated again)
    again = S.run(job, S.Options(runs=2, against=other, out=out))
    assert again["metrics"] == report["metrics"]
