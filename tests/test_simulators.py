"""The simulator profile: versions, and YADE's remote servers kept on loopback."""

from __future__ import annotations

import json
import os
import tempfile
import threading
import time
from pathlib import Path

import pytest
from listeners import descendants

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



def _liggghts_session_bases() -> dict[int, str]:
    """pid -> OMPI_MCA_orte_tmpdir_base of every liggghts process below this one (the
    other test workers start theirs)."""
    found = {}
    for pid in descendants(os.getpid()):
        proc = Path(f"/proc/{pid}")
        try:
            if (proc / "comm").read_text().strip() != "liggghts":
                continue
            env = (proc / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        for item in env:
            key, _, value = item.decode(errors="replace").partition("=")
            if key == simulators.MPI_SESSION_BASE_VARIABLE:
                found[pid] = value
    return found


@pytest.mark.liggghts
@pytest.mark.parametrize("parent", [False, True], ids=["system-tmp", "caller-base"])
def test_each_liggghts_process_has_its_own_mpi_session_tree(tmp_path, monkeypatch, parent):
    """Two LIGGGHTS singletons side by side: each keeps Open MPI's session directory in a
    tree of its own (isolated singletons all name theirs jf.0/1 under one base: the first
    to end removed it from under the other's MPI_Init), under the caller's base if set,
    removed when it ends."""
    monkeypatch.delenv(simulators.MPI_MODE_VARIABLE, raising=False)
    base = tmp_path / "scratch"
    if parent:
        base.mkdir()
        monkeypatch.setenv(simulators.MPI_SESSION_BASE_VARIABLE, str(base))
    else:
        monkeypatch.delenv(simulators.MPI_SESSION_BASE_VARIABLE, raising=False)
    deck = tmp_path / "in.sleep"
    deck.write_text("shell sleep 2\n")
    outs: list[simulators.RunOutcome] = []

    def run(k: int) -> None:
        outs.append(simulators.run_liggghts(deck, tmp_path, log=tmp_path / f"log{k}", timeout=60))

    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    seen: dict[int, str] = {}
    trees: dict[str, set[str]] = {}
    end = time.monotonic() + 30
    while time.monotonic() < end and any(t.is_alive() for t in threads):
        for pid, where in _liggghts_session_bases().items():
            seen[pid] = where
            # Accumulated: Open MPI removes its tree at MPI_Finalize, before the process ends.
            trees.setdefault(where, set()).update(p.name for p in Path(where).glob("ompi.*"))
        time.sleep(0.2)
    for t in threads:
        t.join()
    assert [o.returncode for o in outs] == [0, 0]
    assert len(seen) == 2, seen
    bases = set(seen.values())
    assert len(bases) == 2, f"the two processes shared a session base: {seen}"
    for where in bases:
        assert trees[where], f"no Open MPI session tree was made in {where}"
        assert Path(where).parent == (base if parent else Path(tempfile.gettempdir()))
        assert not Path(where).exists(), f"{where} left behind"
    assert os.environ.get(simulators.MPI_SESSION_BASE_VARIABLE) == (str(base) if parent else None)
