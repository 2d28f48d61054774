"""No simulator we start listens beyond loopback, on every path that starts one.

Each test runs a tiny job through one command while :class:`listeners.Watch`
polls the command's process tree every 50 ms, and fails on any listening TCP
or bound UDP socket outside 127.0.0.0/8 and ::1. Each also asserts that the
simulator was seen running, so it cannot pass without looking. The negative
control shows the detector catching Open MPI's all-interface listeners when
LIGGGHTS runs with Open MPI's default settings.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, TINY_CAMPAIGN_MARKS, watched
from listeners import Watch
from tiny import tiny_study

from comparison import simulators
from comparison.config.errors import InputError

SELECT = ["--setup", "17", "--law", "linear", "--seed", "1"]
SCENARIO = ROOT / "configs" / "contact" / "head_on_sphere_sphere.yaml"
#: Both simulators, each test marked with the one it starts.
BOTH = [pytest.param("liggghts", marks=pytest.mark.liggghts),
        pytest.param("yade", marks=pytest.mark.yade)]
#: The same, for tests that also read the shared tiny campaign (which runs both).
BOTH_ON_THE_CAMPAIGN = [pytest.param(sim, marks=TINY_CAMPAIGN_MARKS)
                        for sim in ("liggghts", "yade")]


def assert_loopback_only(watch: Watch, *simulator: str) -> None:
    for name in simulator:
        assert watch.saw(name), f"{name} never seen in {sorted(set(watch.seen.values()))}"
    assert not watch.saw("orted"), "an Open MPI orted was started"
    exposed = watch.exposed()
    assert not exposed, "listening beyond loopback: " + ", ".join(map(str, exposed))


@pytest.fixture
def campaign(tiny_campaign):
    """`run` (process pool) of the tiny study's setup 17, both simulators, watched: the
    shared tiny campaign (conftest.tiny_campaign), read only."""
    return tiny_campaign.study, tiny_campaign.out, tiny_campaign.watch


@pytest.mark.liggghts
def test_the_detector_finds_open_mpis_listeners_with_its_default_settings(tmp_path,
                                                                          monkeypatch):
    """Negative control: COHESION_STUDY_MPI=system restores Open MPI's defaults."""
    for var in simulators.MPI_LOOPBACK_ENV:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv(simulators.MPI_MODE_VARIABLE, "system")
    deck = tmp_path / "in.sleep"
    deck.write_text("shell sleep 2\n")
    watch = Watch(os.getpid()).start()
    try:
        out = simulators.run_liggghts(deck, tmp_path, log=tmp_path / "log", timeout=60)
    finally:
        watch.stop()
    assert out.returncode == 0
    assert watch.saw("liggghts") and watch.saw("orted")
    exposed = {(x.proto, x.address) for x in watch.exposed() if "liggghts" in x.name}
    assert ("tcp", "0.0.0.0") in exposed, watch.found
    ipv6 = Path("/proc/net/if_inet6").exists() and Path("/proc/net/if_inet6").read_text()
    if ipv6:  # a host with IPv6 gets the [::] listener too
        assert ("tcp6", "::") in exposed, watch.found
    assert any("orted" in x.name for x in watch.exposed())


@pytest.mark.liggghts
def test_run_liggghts_listens_nowhere(tmp_path, monkeypatch):
    """The same deck through simulators.run_liggghts with our settings: no socket at all."""
    monkeypatch.delenv(simulators.MPI_MODE_VARIABLE, raising=False)
    deck = tmp_path / "in.sleep"
    deck.write_text("shell sleep 2\n")
    with Watch(os.getpid()) as watch:
        out = simulators.run_liggghts(deck, tmp_path, log=tmp_path / "log", timeout=60)
    assert out.returncode == 0
    assert_loopback_only(watch, "liggghts")
    assert not [x for x in watch.found if "liggghts" in x.name or "sleep" in x.name]


@pytest.mark.yade
@pytest.mark.liggghts
def test_run_with_the_process_pool(campaign):
    _, _, watch = campaign
    assert_loopback_only(watch, "liggghts", "yade")


@pytest.mark.parametrize("simulator", BOTH_ON_THE_CAMPAIGN)
def test_run_job(tiny_run_job, simulator):
    """run-job of a copy of the shared tiny campaign's job (conftest.tiny_run_job)."""
    res, watch = tiny_run_job[simulator].run, tiny_run_job[simulator].watch
    assert res.returncode == 0, res.stdout + res.stderr
    assert_loopback_only(watch, simulator)


@pytest.mark.parametrize("simulator", BOTH_ON_THE_CAMPAIGN)
def test_reproduce(tiny_campaign, simulator):
    out = tiny_campaign.out
    res, watch = watched("reproduce", tiny_campaign.job(simulator), cwd=out)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "reproduced (bitwise comparison)" in res.stdout
    assert_loopback_only(watch, simulator)
    assert not (out / "log.liggghts").exists()


@pytest.mark.yade
@pytest.mark.liggghts
def test_run_with_dask(tmp_path):
    study = tiny_study(tmp_path)
    res, watch = watched("run", study, "--out", tmp_path / "out", "--executor", "dask",
                         "--jobs", 1, *SELECT, "--no-progress")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 run (2 ok, 0 failed)" in res.stdout
    assert_loopback_only(watch, "liggghts", "yade")
    # the LocalCluster itself listens, on loopback: the watch saw sockets at all
    assert any(x.loopback for x in watch.found)


@pytest.mark.yade
def test_batch_table_run(tmp_path):
    study = tiny_study(tmp_path)
    res, watch = watched("batch-table", study, "--out", tmp_path / "out", "--run",
                         "--simulator", "yade", *SELECT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "1 ok, 0 failed" in res.stdout
    assert_loopback_only(watch, "yade-batch", "yade")
    # yade-batch's status page is there, and on loopback
    assert any(x.loopback and 9080 <= x.port < 9180 for x in watch.found), watch.found


@pytest.mark.parametrize("simulator", BOTH)
def test_contact(tmp_path, simulator):
    """Also: a relative --out, and no log left in the working directory."""
    res, watch = watched("contact", SCENARIO, "--simulator", simulator, "--out", "rel",
                         cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert_loopback_only(watch, simulator)
    assert (tmp_path / "rel" / "contact.csv").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rel"]


@pytest.mark.yade
def test_benchmark(tmp_path):
    """bench/cohesion_overhead.py, shrunk to seconds: its yade runs on loopback too."""
    cmd = [sys.executable, str(ROOT / "bench" / "cohesion_overhead.py"), "--psd", "MP",
           "--steps", "10", "--reps", "1", "--warmup", "10", "--settle-max-steps", "200",
           "--settled-only", "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    with Watch(proc.pid) as watch:
        out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, out + err
    assert "sjkr2 / hertz" in out
    assert_loopback_only(watch, "yade")


def _process_starts(path: Path) -> list[str]:
    """Calls in ``path`` that can start a program (subprocess.*, os.system/exec*/spawn*)."""
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and (
                (node.value.id == "subprocess" and node.attr in (
                    "run", "Popen", "call", "check_call", "check_output"))
                or (node.value.id == "os" and node.attr.startswith(
                    ("system", "exec", "spawn", "posix_spawn", "popen")))):
            found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    return found


def test_only_the_simulator_module_starts_simulators():
    """Every command and the benchmarks reach yade/liggghts through comparison.simulators.

    Allowed elsewhere: the ``yade-batch`` launcher, whose environment is
    simulators.simulator_env (``git`` for the provenance commit runs in simulators too).
    """
    starts = [s for d in ("comparison", "bench", "yade_scripts") for p in
              sorted((ROOT / d).rglob("*.py")) for s in _process_starts(p)]
    allowed = {"comparison/simulators.py", "comparison/campaigns/batch.py"}
    assert {s.split(":")[0] for s in starts} <= allowed, starts
    batch = (ROOT / "comparison" / "campaigns" / "batch.py").read_text()
    assert "env=env" in batch and 'simulator_env("yade-batch"' in batch
    provenance = (ROOT / "comparison" / "simulators.py").read_text()
    assert provenance.count('subprocess.run(["git", ') == 2  # rev-parse and status


def test_simulator_env_sets_the_mpi_settings(monkeypatch):
    monkeypatch.delenv(simulators.MPI_MODE_VARIABLE, raising=False)
    monkeypatch.setenv("OMPI_MCA_btl", "tcp,self")  # a user's setting is overridden
    env = simulators.simulator_env("liggghts", 1)
    assert env["OMPI_MCA_ess_singleton_isolated"] == "1"
    assert env["OMPI_MCA_btl"] == "self,vader" and env["OMP_NUM_THREADS"] == "1"
    env = simulators.simulator_env("yade", 3)
    assert env["OMP_NUM_THREADS"] == "3" and str(simulators.PACKAGE_PARENT) in env["PYTHONPATH"]
    assert env["OMPI_MCA_btl"] == "self,vader"
    monkeypatch.setenv(simulators.MPI_MODE_VARIABLE, "system")
    assert simulators.simulator_env("liggghts")["OMPI_MCA_btl"] == "tcp,self"
    monkeypatch.setenv(simulators.MPI_MODE_VARIABLE, "cluster")
    with pytest.raises(InputError, match="allowed: loopback, system"):
        simulators.simulator_env("liggghts")


def test_a_bad_mpi_mode_is_an_input_error(tmp_path):
    env = {**os.environ, simulators.MPI_MODE_VARIABLE: "cluster"}
    res = subprocess.run([sys.executable, "-m", "comparison", "contact", SCENARIO,
                          "--simulator", "liggghts", "--out", tmp_path / "o"], cwd=ROOT,
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "COHESION_STUDY_MPI='cluster' is not allowed" in res.stderr
    assert not (tmp_path / "o").exists()


def test_watch_sees_a_listener_of_its_own_tree():
    """The detector itself: a socket bound to all interfaces by a child is reported."""
    code = ("import socket, time; s = socket.socket(); s.bind(('0.0.0.0', 0)); s.listen(); "
            "l = socket.socket(); l.bind(('127.0.0.1', 0)); l.listen(); print('up', flush=True);"
            " time.sleep(1)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "up\n"
    watch = Watch(proc.pid)
    watch.poll()
    proc.wait()
    assert [x.address for x in watch.exposed()] == ["0.0.0.0"]
    assert any(x.loopback and x.address == "127.0.0.1" for x in watch.found)
