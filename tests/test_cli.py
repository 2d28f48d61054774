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


@pytest.mark.parametrize(("option", "value", "allowed"), [
    ("--law", "bogus", "allowed: sjkr, sjkr2, linear"),
    ("--psd", "UD", "allowed: MP"),
    ("--setup", "99", "allowed: 17"),
    ("--simulator", "edem", "allowed: yade, liggghts"),
    ("--seed", "7", "allowed: 1, 2"),
])
def test_unknown_filter_value_names_the_allowed_ones(option, value, allowed, tmp_path):
    for command in (["plan", DEMO], ["prepare", DEMO, "--out", tmp_path / "out"]):
        res = cli(*command, option, value)
        assert res.returncode == 2 and "Traceback" not in res.stderr
        name = option[2:]
        assert f"{name} {value!r}" in res.stderr or f"{name} {value}" in res.stderr
        assert allowed in res.stderr and "is not in the study" in res.stderr
    assert not (tmp_path / "out").exists()


def test_closed_pipe_ends_quietly():
    """`plan --json | head -c 10`: no BrokenPipe traceback, exit 141 (128 + SIGPIPE)."""
    proc = subprocess.Popen([sys.executable, "-m", "comparison", "plan", STUDY, "--json"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    head = proc.stdout.read(10)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert head.startswith(b"[")
    assert err == ""


def _actions(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from ((f"{name} {a}", x) for a, x in _actions(sub))
        elif not isinstance(action, argparse._HelpAction):
            yield "/".join(action.option_strings) or action.dest, action


def test_every_argument_is_described_and_defaults_are_shown():
    from comparison.cli import build_parser

    actions = list(_actions(build_parser()))
    assert len(actions) > 40
    for name, action in actions:
        if name == "--version":
            continue
        assert action.help and len(action.help) > 10, f"{name} has no help"
    run_help = cli("run", "--help").stdout
    assert "(default: 21600.0)" in run_help and "6 h" in run_help
    assert "(default: local)" in run_help and "--allow-failures" in run_help
    for command in ("validate", "plan", "prepare", "run", "run-job", "batch-table",
                    "collect", "report", "reproduce", "contact"):
        res = cli(command, "--help")
        assert res.returncode == 0 and "positional arguments:" in res.stdout
    assert "exit codes: 0 ok; 1" in cli("--help").stdout


def test_batch_table_warns_beside_the_command_it_prints(tmp_path):
    res = cli("batch-table", DEMO, "--out", tmp_path, "--setup", 17, "--seed", 1,
              "--law", "linear")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    i = next(i for i, x in enumerate(lines) if x.startswith("run it with: "))
    assert "yade-batch" in lines[i]
    assert lines[i - 1].startswith("# WARNING:") and "ALL interfaces" in lines[i - 1]
    assert "--run" in lines[i - 1] and "127.0.0.1" in lines[i - 1]


def test_unwritable_out_is_one_error_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    res = cli("prepare", DEMO, "--out", blocker / "out", "--setup", 17, "--seed", 1,
              "--law", "linear")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.startswith("cohesion-study: error: ") and str(blocker) in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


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


@pytest.mark.parametrize(("args", "words"), [
    (["--jobs", "0"], "--jobs and --threads must be >= 1"),
    (["--timeout", "0"], "--timeout must be > 0"),
    (["--check", "-1"], "--check must be >= 0"),
    (["--scheduler", "tcp://127.0.0.1:8786"], "only used with --executor dask"),
    (["--executor", "slurm"], "invalid choice"),
])
def test_bad_run_options_are_exit_2_and_write_nothing(tmp_path, args, words):
    res = cli("run", DEMO, "--out", tmp_path / "out", *args)
    assert res.returncode == 2 and words in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()
