"""`run`'s exit status as scripts and CI see it, and simulator failures as one error line."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT
from tiny import tiny_study

from comparison.integrity import write_results

SELECT = ["--setup", "17", "--law", "linear", "--seed", "1", "--simulator", "liggghts"]
SCENARIO = ROOT / "configs" / "contact" / "head_on_sphere_sphere.yaml"


def cli(*args, cwd=ROOT, env=None):
    return subprocess.run([sys.executable, "-m", "comparison", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=900,
                          env={**os.environ, **(env or {})})


def errors(res):
    return [x for x in res.stderr.splitlines() if x.startswith("cohesion-study: error: ")]


@pytest.mark.liggghts
def test_run_exit_codes(tmp_path):
    study = tiny_study(tmp_path)
    out = tmp_path / "out"
    run = ["run", study, "--out", out, *SELECT, "--no-progress"]
    # a job over its time limit fails: exit 1, one error line with the reason and the log
    res = cli(*run, "--timeout", "0.2")
    assert res.returncode == 1, res.stdout + res.stderr
    assert "1 run (0 ok, 1 failed)" in res.stdout and "Traceback" not in res.stderr
    (line,) = errors(res)
    (jobdir,) = [d for d in out.iterdir() if d.is_dir()]
    assert f"job {jobdir.name} failed: timeout after 0.2 s" in line
    assert f"(log: {jobdir / 'liggghts.log'})" in line and (jobdir / "liggghts.log").is_file()
    # failed jobs are not re-run without --retry-failed, and still count
    res = cli(*run)
    assert res.returncode == 1 and "1 already finished, 0 run" in res.stdout
    res = cli(*run, "--allow-failures")
    assert res.returncode == 0 and len(errors(res)) == 1
    # --retry-failed runs it again; --check reproduces it
    res = cli(*run, "--retry-failed", "--check", "1")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "1 run (1 ok, 0 failed)" in res.stdout
    assert "reproduced (bitwise comparison)" in res.stdout and errors(res) == []
    # a result flagged unstable: exit 3 (a warning line), --allow-failures keeps 0
    record = json.loads((jobdir / "results.json").read_text())
    write_results(jobdir, {**record, "stable": False, "instability_gap": 0.0051})
    res = cli(*run)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "flagged unstable (instability_gap 0.0051)" in res.stderr
    assert cli(*run, "--allow-failures").returncode == 0
    # --check that does not reproduce: exit 1 (the record re-sealed, so only a re-run sees it)
    write_results(jobdir, {**record, "max_punch_force": record["max_punch_force"] * 1.5})
    res = cli(*run, "--check", "1")
    assert res.returncode == 1 and "MISMATCH" in res.stdout, res.stdout + res.stderr
    write_results(jobdir, record)
    assert cli(*run).returncode == 0


@pytest.mark.liggghts
def test_run_job_failure_is_one_error_line(tmp_path):
    study = tiny_study(tmp_path)
    out = tmp_path / "out"
    assert cli("prepare", study, "--out", out, *SELECT).returncode == 0
    (jobdir,) = list(out.iterdir())
    res = cli("run-job", jobdir.name, "--timeout", "0.2", cwd=out)
    assert res.returncode == 1 and json.loads(res.stdout)["status"] == "failed"
    (line,) = errors(res)
    assert "timeout after 0.2 s" in line and str(jobdir / "liggghts.log") in line


@pytest.mark.parametrize("simulator", ["liggghts", "yade"])
def test_contact_failure_is_one_error_line(tmp_path, simulator):
    """``false`` stands in for the simulator: no real one starts (unmarked)."""
    fake = shutil.which("false")
    res = cli("contact", SCENARIO, "--simulator", simulator, "--out", "rel", cwd=tmp_path,
              env={f"COHESION_STUDY_{simulator.upper()}": fake})
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    (line,) = errors(res)
    log = tmp_path / "rel" / f"work-{simulator}"
    assert f"(log: {log}/" in line and ("exited with" in line or "failed" in line), line
    assert not (tmp_path / "rel" / "contact.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rel"]


def test_contact_bad_scenario_is_exit_2(tmp_path):
    bad = tmp_path / "s.yaml"
    bad.write_text(SCENARIO.read_text().replace("dt: 1.0e-7 ", "dt: 1.0e-4 ", 1))
    res = cli("contact", bad, "--simulator", "liggghts", "--out", tmp_path / "o")
    assert res.returncode == 2 and "Rayleigh time" in res.stderr and f"{bad}:7:" in res.stderr
    assert not (tmp_path / "o").exists()


def test_contact_bad_switch_is_exit_2(tmp_path):
    """A study's interaction switch, misspelt in a scenario: file, line, key and fix."""
    bad = tmp_path / "s.yaml"
    bad.write_text(SCENARIO.read_text() + "yade_secant_sheer: false\n")
    res = cli("contact", bad, "--simulator", "yade", "--out", tmp_path / "o")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    (line,) = errors(res)
    assert f"{bad}:" in line and "unknown key 'yade_secant_sheer'" in line, line
    assert "yade_secant_shear" in res.stderr.replace("yade_secant_sheer", "")  # the fix
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["frozen", "hold"])
def test_frozen_and_hold_fail_through_the_cli(command, monkeypatch, capsys):
    """A simulator that fails in `frozen` or `hold` ends in cli.py's one error line, exit 1,
    as in every other command (they used to print `cohesion-study: frozen: ...`)."""
    from comparison import cli as cli_module
    from comparison.config.errors import SimulationFailed
    from comparison.diagnostics import frozen, hold

    def failing(*_args, **_kwargs):
        raise SimulationFailed("LIGGGHTS exited with 1", log="/x/liggghts.log")

    monkeypatch.setattr(frozen if command == "frozen" else hold, "run", failing)
    code = cli_module.main([command, "JOBDIR", "--gap", "0.008", "--out", "OUT"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip() == ("cohesion-study: error: LIGGGHTS exited with 1 "
                           "(log: /x/liggghts.log)")
