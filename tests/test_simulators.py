"""The simulator profile: versions, and YADE's remote servers kept on loopback."""

from __future__ import annotations

import json

import pytest

from comparison import simulators


@pytest.mark.yade
@pytest.mark.liggghts
def test_versions():
    simulators.version.cache_clear()  # ask the simulators, whatever asked before
    assert simulators.version("yade") == "2023.02a"
    assert simulators.version("liggghts") == "3.8.0"


@pytest.mark.yade
def test_yade_servers_bind_loopback_only(tmp_path):
    script = tmp_path / "servers.py"
    script.write_text(
        "import gc, json, socketserver\n"
        "addrs = [o.server_address[0] for o in gc.get_objects()\n"
        "         if isinstance(o, socketserver.BaseServer)]\n"
        "print('SERVERS=' + json.dumps(addrs))\n"
    )
    out = simulators.run_yade(script, [], tmp_path, log=tmp_path / "yade.log", timeout=120)
    assert out.returncode == 0
    line = next(x for x in (tmp_path / "yade.log").read_text().splitlines()
                if x.startswith("SERVERS="))
    addrs = json.loads(line.split("=", 1)[1])
    assert len(addrs) == 2  # the Python prompt and the info server
    assert set(addrs) == {"127.0.0.1"}


def test_missing_simulator_is_reported(monkeypatch):
    monkeypatch.setenv("COHESION_STUDY_LIGGGHTS", "")
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(simulators.SimulationFailed, match="not found"):
        simulators.executable("liggghts")
