"""Job claims (comparison.claims) and the status of a campaign directory,
without a simulator: claims taken, held, refreshed, taken over, lost; `status` read only."""

from __future__ import annotations

import json
import multiprocessing
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT

from comparison import claims
from comparison.campaigns.status import campaign_status, render
from comparison.layout import CLAIM_FILE, RESULTS_FILE, SETUP_FILE


def dead_pid() -> int:
    """The pid of a process that has exited and been reaped."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def write_claim(jobdir: Path, **fields) -> claims.Claim:
    now = time.time()
    base = dict(token="old", job_id=jobdir.name, host=socket.gethostname(), pid=os.getpid(),
                writer="w:1", started=now, heartbeat=now, stale_after=claims.STALE_AFTER)
    claim = claims.Claim(**{**base, **fields})
    jobdir.mkdir(parents=True, exist_ok=True)
    (jobdir / CLAIM_FILE).write_text(json.dumps(claim.as_dict()))
    return claim


def poll(condition, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def test_claim_is_exclusive_visible_and_released(tmp_path):
    job = tmp_path / "job"
    job.mkdir()
    first = claims.try_claim(job, "me:1")
    assert isinstance(first, claims.Holder)
    on_disk = json.loads((job / CLAIM_FILE).read_text())
    assert {"host", "pid", "started", "heartbeat", "stale_after", "writer"} <= set(on_disk)
    assert on_disk["pid"] == os.getpid() and on_disk["host"] == socket.gethostname()
    second = claims.try_claim(job, "me:2")  # a live writer (this process) holds it
    assert isinstance(second, claims.Claim) and second.token == first.claim.token
    first.release()
    assert not (job / CLAIM_FILE).exists()
    assert [p.name for p in job.iterdir()] == []  # no temporary file left behind
    third = claims.try_claim(job, "me:3")
    assert isinstance(third, claims.Holder)
    third.release()


def test_heartbeat_is_refreshed_while_held(tmp_path):
    job = tmp_path / "job"
    job.mkdir()
    holder = claims.try_claim(job, "me:1", stale_after=1.0)  # a beat every 0.2 s
    assert isinstance(holder, claims.Holder)
    first = claims.read_claim(job).heartbeat
    try:
        assert poll(lambda: claims.read_claim(job).heartbeat > first + 0.3)
        assert claims.gone(claims.read_claim(job)) is None
    finally:
        holder.release()


def test_dead_pid_on_this_host_is_taken_over(tmp_path):
    job = tmp_path / "job"
    old = write_claim(job, pid=dead_pid())
    assert "is not running" in claims.gone(old)
    got = claims.try_claim(job, "me:1")
    assert isinstance(got, claims.Holder)
    try:
        took = got.claim.took_over
        assert took["token"] == "old" and took["pid"] == old.pid
        assert "is not running" in took["reason"]
        assert json.loads((job / CLAIM_FILE).read_text())["took_over"]["pid"] == old.pid
    finally:
        got.release()


def test_reused_pid_is_gone(tmp_path):
    claim = write_claim(tmp_path / "job", pid_start=1)  # this process, another start time
    assert "another process" in claims.gone(claim)


def test_other_host_is_judged_by_its_heartbeat(tmp_path):
    fresh = write_claim(tmp_path / "a", host="elsewhere", pid=dead_pid())
    assert claims.gone(fresh) is None  # its pid means nothing here
    held = claims.try_claim(tmp_path / "a", "me:1")
    assert isinstance(held, claims.Claim) and held.host == "elsewhere"
    old = time.time() - 301
    stale = write_claim(tmp_path / "b", host="elsewhere", heartbeat=old)
    assert "no heartbeat for 301 s (limit 300 s)" in claims.gone(stale)
    got = claims.try_claim(tmp_path / "b", "me:1")
    assert isinstance(got, claims.Holder) and got.claim.took_over["host"] == "elsewhere"
    got.release()


def test_a_claim_taken_away_is_lost_and_not_removed_by_its_old_holder(tmp_path):
    job = tmp_path / "job"
    job.mkdir()
    holder = claims.try_claim(job, "me:1")
    assert isinstance(holder, claims.Holder)
    intruder = write_claim(job, token="new", host="elsewhere")  # as a takeover leaves it
    with pytest.raises(claims.ClaimLost, match="taken over by elsewhere"):
        holder.check()
    holder.release()
    assert claims.read_claim(job).token == intruder.token


def _race(jobdir: str, barrier, judged, results) -> None:
    real_gone = claims.gone
    first = [True]

    def gone(claim, now=None):
        reason = real_gone(claim, now)
        if first[0]:  # the worst case: every racer has judged the old claim before any acts
            first[0] = False
            judged.wait()
        return reason

    claims.gone = gone
    barrier.wait()
    got = claims.try_claim(Path(jobdir), f"racer:{os.getpid()}")
    results.put(isinstance(got, claims.Holder))
    if isinstance(got, claims.Holder):
        time.sleep(0.5)  # hold it while the others look
        got.release()


def test_racing_takeovers_leave_one_holder(tmp_path):
    """Six processes judge the same stale claim at once: exactly one gets the job."""
    ctx = multiprocessing.get_context("fork")
    for attempt in range(6):
        job = tmp_path / f"job{attempt}"
        write_claim(job, pid=dead_pid())
        barrier, judged, results = ctx.Barrier(6), ctx.Barrier(6), ctx.Queue()
        procs = [ctx.Process(target=_race, args=(str(job), barrier, judged, results))
                 for _ in range(6)]
        for p in procs:
            p.start()
        got = [results.get(timeout=30) for _ in procs]
        for p in procs:
            p.join(timeout=30)
        assert sum(got) == 1, got
        assert sorted(p.name for p in job.iterdir()) == []  # released, nothing left over


def job_dir(out: Path, name: str, results: dict | None = None) -> Path:
    d = out / name
    d.mkdir(parents=True)
    setup = {"job_id": name, "spec": {"simulator": "liggghts", "law": "linear"},
             "derived": {"n_steps": 1000, "n_particles": 24}}
    (d / SETUP_FILE).write_text(json.dumps(setup))
    if results is not None:
        (d / RESULTS_FILE).write_text(json.dumps(results))
    return d


def tree(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(root.rglob("*"))}


def test_status_lists_every_state_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    job_dir(out, "a-done", {"status": "ok"})
    job_dir(out, "b-failed", {"status": "failed", "failure_reason": "boom"})
    write_claim(job_dir(out, "c-running"), host="node7", writer="node7:42")
    write_claim(job_dir(out, "d-stale"), pid=dead_pid())
    job_dir(out, "e-left")
    (out / "_settled").mkdir()
    states = {s.job_id: s.state for s in campaign_status(out)}
    assert states == {"a-done": "done", "b-failed": "failed", "c-running": "running",
                      "d-stale": "stale", "e-left": "left"}
    before = tree(out)
    res = subprocess.run([sys.executable, "-m", "comparison", "status", str(out)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "5 jobs: 1 done, 1 failed, 1 running, 1 stale, 1 left" in res.stdout
    assert "running  c-running  liggghts  node7 pid" in res.stdout
    assert "(writer node7:42)" in res.stdout
    assert "stale    d-stale" in res.stdout and "is not running" in res.stdout
    assert "failed   b-failed  liggghts  boom" in res.stdout
    assert "left: 2 jobs to run" in res.stdout
    js = subprocess.run([sys.executable, "-m", "comparison", "status", str(out), "--json"],
                        cwd=ROOT, capture_output=True, text=True, timeout=120)
    data = json.loads(js.stdout)
    assert data["counts"] == {"done": 1, "failed": 1, "running": 1, "stale": 1, "left": 1}
    running = next(j for j in data["jobs"] if j["state"] == "running")
    assert running["host"] == "node7" and running["since"]
    assert tree(out) == before  # read only
    assert render(out, [])[0].endswith("0 jobs: 0 done, 0 failed, 0 running, 0 stale, 0 left")


def test_status_of_a_missing_directory_is_bad_input(tmp_path):
    res = subprocess.run([sys.executable, "-m", "comparison", "status", str(tmp_path / "x")],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "not a directory" in res.stderr
    assert "Traceback" not in res.stderr


def test_without_hard_links_the_claim_is_created_exclusively(tmp_path, monkeypatch):
    """A file system that refuses link(2) (some FUSE, SMB mounts): O_EXCL instead."""
    def no_link(src, dst):
        raise PermissionError(1, "Operation not permitted", str(src))

    monkeypatch.setattr(os, "link", no_link)
    job = tmp_path / "job"
    job.mkdir()
    first = claims.try_claim(job, "me:1")
    assert isinstance(first, claims.Holder)
    assert json.loads((job / CLAIM_FILE).read_text())["token"] == first.claim.token
    assert isinstance(claims.try_claim(job, "me:2"), claims.Claim)
    first.release()
    assert sorted(p.name for p in job.iterdir()) == []
    # an empty claim (a writer between create and write) is live, not taken over
    (job / CLAIM_FILE).write_text("")
    assert claims.gone(claims.read_claim(job)) is None


def test_a_stale_after_that_is_not_positive_is_bad_input(tmp_path):
    res = subprocess.run([sys.executable, "-m", "comparison", "run",
                          str(ROOT / "configs" / "demo.yaml"), "--out", str(tmp_path / "out"),
                          "--stale-after", "0"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2
    assert res.stderr.strip() == ("cohesion-study: error: --stale-after must be > 0 seconds "
                                  "(got 0)")
    assert not (tmp_path / "out").exists()


def test_run_job_refuses_a_job_a_live_writer_holds(tmp_path):
    """`run-job` claims its job as `run` does: held by a live writer, it is not run (no
    simulator starts: this test has no simulator marker)."""
    from tiny import tiny_study

    from comparison import jobs as J
    from comparison.config.study import load_study

    study = tiny_study(tmp_path)
    sel = J.select(J.expand(load_study(study)), simulator=["liggghts"], setup=[17],
                   law=["linear"], seed=[1])
    ((_, jobdir, _),) = list(J.prepare(sel, tmp_path / "out"))
    write_claim(jobdir, host=socket.gethostname(), pid=os.getpid(), writer="vm:1")
    res = subprocess.run([sys.executable, "-m", "comparison", "run-job", str(jobdir)],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 1, res.stdout + res.stderr
    assert f"job {jobdir.name} is being run by {socket.gethostname()} pid {os.getpid()}" \
        in res.stderr and "Traceback" not in res.stderr
    assert not (jobdir / RESULTS_FILE).exists()
    assert json.loads((jobdir / CLAIM_FILE).read_text())["token"] == "old"  # left alone
