"""Campaigns through the real simulators: run, resume after a kill, failures, Dask, reproduce."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from conftest import ROOT, TINY_CAMPAIGN_SELECT
from tiny import tiny_study

from comparison import jobs as J
from comparison.campaigns.campaign import run_campaign
from comparison.config.study import load_study

SELECT = list(TINY_CAMPAIGN_SELECT)


def cli(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "comparison", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def finished(tiny_campaign):
    """The shared tiny campaign (conftest.tiny_campaign): the tiny study's setup 17, two
    laws, both simulators, two seeds: run + report. Read only."""
    return tiny_campaign.study, tiny_campaign.out, tiny_campaign.run


@pytest.mark.yade
@pytest.mark.liggghts
def test_every_job_finished_and_the_table_has_them(finished):
    _, out, res = finished
    table = pd.read_csv(out / "results.csv")
    assert len(table) == 8
    assert (table["status"] == "ok").all(), table[["status", "failure_reason"]]
    assert set(table["simulator"]) == {"yade", "liggghts"}
    assert (table["max_punch_force"] > 0).all()
    assert table["simulator_version"].notna().all() and table["git_commit"].notna().all()
    assert "8 run (8 ok, 0 failed)" in res.stdout


@pytest.mark.yade
@pytest.mark.liggghts
def test_report_references_exist(finished):
    _, out, _ = finished
    html = (out / "report" / "index.html").read_text()
    import re

    for ref in re.findall(r'(?:src|href)="([^"]+)"', html):
        assert (out / "report" / ref).is_file(), ref
    assert "equivalence" in html.lower()


@pytest.mark.yade
@pytest.mark.liggghts
def test_provenance(finished):
    _, out, _ = finished
    table = pd.read_csv(out / "results.csv")
    res = json.loads((out / table["job_id"][0] / "results.json").read_text())
    for key in ("setup_hash", "simulator_version", "package_version", "git_commit", "host",
                "threads", "started", "finished"):
        assert res.get(key) is not None, key


@pytest.mark.yade
@pytest.mark.liggghts
def test_second_run_skips_everything(finished, tmp_path):
    study, shared, _ = finished
    out = tmp_path / "out"  # a copy: the shared campaign stays as it was
    shutil.copytree(shared, out)
    res = cli("run", study, "--out", out, *SELECT, "--no-progress")
    assert res.returncode == 0
    assert "8 already finished, 0 run" in res.stdout


@pytest.mark.yade
@pytest.mark.liggghts
def test_reproduce_bitwise_and_mismatch(finished, tmp_path):
    _, out, _ = finished
    table = pd.read_csv(out / "results.csv")
    for sim in ("yade", "liggghts"):
        jobdir = out / table[table["simulator"] == sim]["job_id"].iloc[0]
        res = cli("reproduce", jobdir)
        assert res.returncode == 0, res.stdout + res.stderr
        assert "reproduced (bitwise comparison)" in res.stdout
    # a tampered record is caught
    src = out / table["job_id"].iloc[0]
    fake = tmp_path / src.name
    shutil.copytree(src, fake)
    rec = json.loads((fake / "results.json").read_text())
    rec["max_punch_force"] *= 1.01
    (fake / "results.json").write_text(json.dumps(rec))
    res = cli("reproduce", fake)
    assert res.returncode == 2 and "results.json was edited" in res.stderr
    assert "Traceback" not in res.stderr
    # a forger who also re-computes the digest is caught by the re-run itself
    from comparison.integrity import write_results

    write_results(fake, rec)
    res = cli("reproduce", fake)
    assert res.returncode == 1 and "MISMATCH" in res.stdout and "max_punch_force" in res.stdout


@pytest.mark.yade
@pytest.mark.liggghts
def test_failing_job_leaves_the_others_and_the_report_intact(tmp_path):
    study = tiny_study(tmp_path)
    out = tmp_path / "out"
    sel = J.select(J.expand(load_study(study)), setup=[17], law=["sjkr2"], seed=[1])
    dirs = [d for _, d, _ in J.prepare(sel, out)]
    broken = dirs[0]
    (broken / "matrix.stl").write_text("solid broken\nthis is not an STL\n")
    # re-seal, as if prepare had written it: a job whose simulator fails, not a tampered one
    from comparison.integrity import INPUT_FILES, seal_setup

    setup = json.loads((broken / "setup.json").read_text())
    files = {name: (broken / name).read_text() for name in INPUT_FILES}
    (broken / "setup.json").write_text(json.dumps(seal_setup(setup, files)))
    summary = run_campaign(sel, out, workers=2, progress=False)
    assert (summary.ok, summary.failed) == (1, 1)
    bad = json.loads((broken / "results.json").read_text())
    assert bad["status"] == "failed" and bad["failure_reason"]
    good = json.loads((dirs[1] / "results.json").read_text())
    assert good["status"] == "ok"
    res = cli("report", out)
    assert res.returncode == 0
    html = (out / "report" / "index.html").read_text()
    assert "failed" in html and bad["job_id"] in html


@pytest.mark.yade
@pytest.mark.liggghts
def test_killed_run_loses_nothing_finished(tmp_path):
    study = tiny_study(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "comparison", "run", str(study), "--out", str(out), "--jobs", "1",
         "--setup", "17", "--law", "linear", "--seed", "1", "--no-progress"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 300
    while time.time() < deadline and not list(out.glob("*/results.json")):
        time.sleep(0.2)
    done_before = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("*/results.json")}
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert len(done_before) >= 1
    res = cli("run", study, "--out", out, "--setup", "17", "--law", "linear", "--seed", "1",
              "--no-progress")
    assert res.returncode == 0, res.stderr
    assert f"{len(done_before)} already finished" in res.stdout
    for job_id, mtime in done_before.items():
        assert (out / job_id / "results.json").stat().st_mtime_ns == mtime
    table = pd.read_csv(out / "results.csv")
    assert (table["status"] == "ok").all()


@pytest.mark.yade
@pytest.mark.liggghts
def test_dask_local_cluster(tmp_path):
    study = tiny_study(tmp_path)
    out = tmp_path / "out"
    sel = J.select(J.expand(load_study(study)), setup=[17], law=["linear"], seed=[2])
    summary = run_campaign(sel, out, workers=2, executor="dask", progress=False)
    assert (summary.ran, summary.ok) == (2, 2)


def test_bad_study_is_rejected(tmp_path):
    study = tiny_study(tmp_path, [("count: 24", "count: -24")])
    res = cli("run", study, "--out", tmp_path / "out")
    assert res.returncode == 2 and "psds.MP.count" in res.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.yade
@pytest.mark.liggghts
def test_run_job_with_a_relative_path(tiny_run_job):
    """Simulators run inside the job directory: a relative path must still work.

    conftest.tiny_run_job: ``run-job NAME`` in the jobs directory of a freshly prepared
    copy of the tiny study's setup-17 linear seed-1 job of each simulator."""
    assert sorted(tiny_run_job) == ["liggghts", "yade"]
    for ran in tiny_run_job.values():
        res, d = ran.run, ran.jobdir
        assert res.args[-1] == d.name  # relative
        assert res.returncode == 0, res.stdout + res.stderr
        assert json.loads((d / "results.json").read_text())["status"] == "ok"
