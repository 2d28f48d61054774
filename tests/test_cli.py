"""The command line as a user meets it: exit codes, messages, no tracebacks."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import DEMO, ROOT, STUDY


def cli(*args, cwd=ROOT):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "comparison", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=300)


def test_validate_ok():
    res = cli("validate", STUDY)
    assert res.returncode == 0, res.stderr
    assert "918 jobs" in res.stdout


def test_validate_bad_exits_2_without_traceback(broken):
    path = broken("die_diameter: 0.022", "die_diameter: -0.022")
    res = cli("validate", path)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert f"{path}:" in res.stderr and "geometry.die_diameter" in res.stderr
    assert res.stdout == ""


def test_validate_missing_file(tmp_path):
    res = cli("validate", tmp_path / "none.yaml")
    assert res.returncode == 2 and "file not found" in res.stderr


def test_plan_json_lists_every_job():
    res = cli("plan", STUDY, "--json")
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert len(rows) == 17 * 3 * 3 * 2 * 3
    assert {(r["setup"], r["psd"], r["law"], r["simulator"], r["seed"]) for r in rows} == {
        (s, p, law, sim, seed) for s in range(1, 18) for p in ("MP", "UD", "ND")
        for law in ("sjkr", "sjkr2", "linear") for sim in ("yade", "liggghts")
        for seed in (1, 2, 3)}


def test_plan_table_and_filters():
    res = cli("plan", DEMO, "--setup", 17, "--law", "linear")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].split()[:3] == ["job_id", "setup", "psd"]
    assert lines[-1] == "# 4 jobs"


def test_plan_filter_that_selects_nothing():
    res = cli("plan", DEMO, "--psd", "UD")
    assert res.returncode == 2 and "select no job" in res.stderr


def test_prepare_uses_the_plan_ids(tmp_path):
    res = cli("prepare", DEMO, "--out", tmp_path, "--setup", 17, "--seed", 1)
    assert res.returncode == 0, res.stderr
    plan = json.loads(cli("plan", DEMO, "--json", "--setup", 17, "--seed", 1).stdout)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(r["job_id"] for r in plan)
    again = cli("prepare", DEMO, "--out", tmp_path, "--setup", 17, "--seed", 1)
    assert "0 job directories written, 6 already prepared" in again.stdout


def test_bad_study_writes_nothing(tmp_path, broken):
    path = broken("count: 556", "count: -5")
    res = cli("prepare", path, "--out", tmp_path / "out")
    assert res.returncode == 2
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args", [["--version"], ["plan", "--help"]])
def test_help_and_version(args):
    res = cli(*args)
    assert res.returncode == 0


def test_particles_that_do_not_fit_the_factory(broken, tmp_path):
    path = broken("count: 556", "count: 5560")
    res = cli("validate", path)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "key 'factory'" in res.stderr and "psds.MP.count" in res.stderr
    res = cli("prepare", path, "--out", tmp_path / "out", "--psd", "MP")
    assert res.returncode == 2 and "key 'factory'" in res.stderr
