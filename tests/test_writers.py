"""Several `run`s on one campaign directory, with real LIGGGHTS jobs: they split the jobs,
each job runs once, a killed writer's claim is taken over; a full disk has its own exit."""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from conftest import ROOT
from tiny import tiny_study

from comparison import claims
from comparison.integrity import verify_results
from comparison.layout import CLAIM_FILE, INPUT_FILES, RESULTS_FILE, SETUP_FILE

#: Stands in for LIGGGHTS: notes the job directory of every run (not the version
#: queries), and for the writer that is to be killed hangs at its first run, after
#: saying where, so that the test kills it while it holds a job.
WRAPPER = """#!/bin/sh
case "${1-}" in --version|-h) exec "$WRITERS_REAL" "$@";; esac
pwd -P >> "$WRITERS_STARTS"
if [ -n "${WRITERS_HANG-}" ]; then pwd -P > "$WRITERS_HANG.tmp"; mv "$WRITERS_HANG.tmp" \
"$WRITERS_HANG"; exec sleep 600; fi
exec "$WRITERS_REAL" "$@"
"""
SUMMARY = re.compile(r": (\d+) jobs, (\d+) already finished, (\d+) run \((\d+) ok, (\d+) failed\)"
                     r"(?:, (\d+) finished by other writers)?"
                     r"(?:, (\d+) held by other writers \(running\))?")


def wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.1)


def parse_summary(stdout: str) -> dict[str, int]:
    m = SUMMARY.search(stdout)
    assert m, stdout
    keys = ("total", "skipped", "ran", "ok", "failed", "elsewhere", "held")
    return {k: int(v or 0) for k, v in zip(keys, m.groups(), strict=True)}


class Writers:
    """`cohesion-study run` processes on one study and --out, each in its own session."""

    def __init__(self, tmp: Path, select: list[str], extra: list | None = None) -> None:
        self.tmp, self.study, self.out = tmp, tiny_study(tmp, extra), tmp / "out"
        self.starts = tmp / "starts.txt"
        wrapper = tmp / "liggghts"
        wrapper.write_text(WRAPPER)
        wrapper.chmod(0o755)
        real = os.environ.get("COHESION_STUDY_LIGGGHTS") or shutil.which("liggghts")
        self.env = {**os.environ, "COHESION_STUDY_LIGGGHTS": str(wrapper),
                    "WRITERS_REAL": str(real), "WRITERS_STARTS": str(self.starts)}
        self.select = select
        self.procs: list[tuple[subprocess.Popen, Path]] = []

    def start(self, *extra: str, hang: Path | None = None) -> subprocess.Popen:
        env = dict(self.env)
        if hang is not None:
            env["WRITERS_HANG"] = str(hang)
        log = self.tmp / f"writer{len(self.procs)}"
        proc = subprocess.Popen(
            [sys.executable, "-m", "comparison", "run", str(self.study), "--out", str(self.out),
             "--jobs", "1", "--no-progress", *self.select, *extra], cwd=ROOT, env=env,
            stdout=open(f"{log}.out", "w"), stderr=open(f"{log}.err", "w"),
            start_new_session=True)
        self.procs.append((proc, log))
        return proc

    def finish(self, proc: subprocess.Popen, timeout: float) -> tuple[int, str, str]:
        log = next(log for p, log in self.procs if p is proc)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill_all()
            raise
        return proc.returncode, Path(f"{log}.out").read_text(), Path(f"{log}.err").read_text()

    def kill_all(self) -> None:
        for proc, _ in self.procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()

    def results(self) -> list[Path]:
        return sorted(self.out.glob(f"*/{RESULTS_FILE}"))


@pytest.mark.liggghts
def test_four_writers_split_the_campaign_and_a_killed_one_is_taken_over(tmp_path):
    """Three local `run`s and one Dask `run` on the 12 LIGGGHTS jobs of the tiny study; the
    first is SIGKILLed while it holds a job, and a later run follows. Every job runs
    exactly once (the killed attempt aside), every record is valid, the summaries account
    for every job, and the killed writer's claim is taken over once: by one of the three
    (when it looks at the jobs it skipped again) or, had they all ended first, by the
    later run."""
    w = Writers(tmp_path, ["--simulator", "liggghts"])
    hang = tmp_path / "hung-in"
    try:
        killed = w.start(hang=hang)
        wait_for(hang.exists, 120, "the first writer to start a job")
        hung_dir = Path(hang.read_text().strip())
        hung = claims.read_claim(hung_dir)
        assert hung is not None and hung.writer.endswith(f":{killed.pid}")
        others = [w.start(), w.start(), w.start("--executor", "dask")]
        # status while the writers run: the hung job is running, by its host and pid
        status = subprocess.run([sys.executable, "-m", "comparison", "status", str(w.out),
                                 "--json"], cwd=ROOT, capture_output=True, text=True,
                                timeout=120)
        assert status.returncode == 0, status.stderr
        row = next(j for j in json.loads(status.stdout)["jobs"] if j["job_id"] == hung_dir.name)
        assert (row["state"], row["pid"], row["host"]) == ("running", hung.pid, hung.host)
        wait_for(lambda: len(w.results()) >= 2, 120, "two jobs finished by the others")
        os.killpg(killed.pid, signal.SIGKILL)  # midway: it holds a job, others run
        killed.wait()
        ends = [w.finish(p, 240) for p in others]
    finally:
        w.kill_all()
    later = subprocess.run(
        [sys.executable, "-m", "comparison", "run", str(w.study), "--out", str(w.out),
         "--jobs", "1", "--no-progress", *w.select], cwd=ROOT, env=w.env,
        capture_output=True, text=True, timeout=240)
    ends.append((later.returncode, later.stdout, later.stderr))
    for rc, stdout, stderr in ends:
        assert rc == 0, stdout + stderr  # each exits 0: all its own jobs are ok
        assert "Traceback" not in stderr
    summaries = [parse_summary(stdout) for _, stdout, _ in ends]
    for s in summaries:  # each summary accounts for every job
        assert s["total"] == 12
        assert s["skipped"] + s["ran"] + s["elsewhere"] + s["held"] == 12, s
        assert s["failed"] == 0
    assert sum(s["ran"] for s in summaries) == 12, summaries  # together: each job once
    assert summaries[-1]["held"] == 0  # the later run leaves nothing behind
    # the hung job's claim was taken over, once, and that is said
    warnings = [line for _, _, stderr in ends for line in stderr.splitlines()
                if "took over the claim" in line]
    assert len(warnings) == 1, warnings
    assert f"job {hung_dir.name}: took over the claim of {hung.host} pid {hung.pid}" \
        in warnings[0] and "is not running" in warnings[0]
    # every record valid and ok; no claim (or claim's temporary file) left anywhere
    records = w.results()
    assert len(records) == 12
    for path in records:
        res = verify_results(path.parent)
        assert res["status"] == "ok", res.get("failure_reason")
    assert not [p for p in w.out.rglob(f"*{CLAIM_FILE}*")]
    # LIGGGHTS started once per job; twice for the hung one (the killed attempt)
    runs = Counter(Path(line).name for line in w.starts.read_text().split())
    assert set(runs) == {p.parent.name for p in records}
    assert runs.pop(hung_dir.name) == 2
    assert set(runs.values()) == {1}, runs
    done = subprocess.run([sys.executable, "-m", "comparison", "status", str(w.out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert "12 jobs: 12 done, 0 failed, 0 running, 0 stale, 0 left" in done.stdout


@pytest.mark.liggghts
def test_two_writers_settle_each_shared_bed_once(tmp_path):
    """With `creation: shared` the jobs of one bed wait for the writer settling it (the
    bed's claim): two runs started at once settle each of the 6 beds once and compact
    each of the 12 jobs once."""
    w = Writers(tmp_path, ["--simulator", "liggghts"],
                [("creation: per-simulator", "creation: shared")])
    try:
        procs = [w.start(), w.start()]
        ends = [w.finish(p, 240) for p in procs]
    finally:
        w.kill_all()
    for rc, stdout, stderr in ends:
        assert rc == 0, stdout + stderr
    assert sum(parse_summary(stdout)["ran"] for _, stdout, _ in ends) == 12
    runs = Counter(Path(line).relative_to(w.out.resolve()).parts[:2]
                   for line in w.starts.read_text().split())
    beds = {k: n for k, n in runs.items() if k[0] == "_settled"}
    jobs = {k: n for k, n in runs.items() if k[0] != "_settled"}
    assert len(beds) == 6 and set(beds.values()) == {1}, beds
    assert len(jobs) == 12 and set(jobs.values()) == {1}, jobs
    assert all(verify_results(p.parent)["status"] == "ok" for p in w.results())
    assert not [p for p in w.out.rglob(f"*{CLAIM_FILE}*")]


@pytest.mark.liggghts
def test_a_later_run_takes_over_a_dead_writers_claim(tmp_path):
    """A claim left by a writer that is gone (its pid is not running here) is taken over by
    the next run, which says so and finishes the job."""
    w = Writers(tmp_path, ["--simulator", "liggghts", "--setup", "17", "--law", "linear",
                           "--seed", "1"])
    from comparison import jobs as J
    from comparison.config.study import load_study

    (job,) = J.select(J.expand(load_study(w.study)), simulator=["liggghts"], setup=[17],
                      law=["linear"], seed=[1])
    (_, jobdir, _), = J.prepare([job], w.out)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()  # a writer killed with its claim in place: its pid is not running
    now = time.time() - 5
    data = claims.Claim("killed", jobdir.name, socket.gethostname(), gone.pid,
                        f"{socket.gethostname()}:{gone.pid}", now, now, 300.0).as_dict()
    (jobdir / CLAIM_FILE).write_text(json.dumps(data))
    res = subprocess.run(
        [sys.executable, "-m", "comparison", "run", str(w.study), "--out", str(w.out),
         "--no-progress", *w.select], cwd=ROOT, env=w.env, capture_output=True, text=True,
        timeout=240)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "1 run (1 ok, 0 failed), 1 claims taken over" in res.stdout
    assert f"took over the claim of {data['host']} pid {gone.pid}" in res.stderr
    assert verify_results(jobdir)["status"] == "ok"
    assert not (jobdir / CLAIM_FILE).exists()


@pytest.mark.liggghts
def test_sigterm_releases_the_claims_of_a_run(tmp_path):
    """`scancel` or a preemption (SIGTERM to every process of the run): the run stops as on
    Ctrl-C and leaves no claim, so others need not wait for its heartbeat to go stale."""
    w = Writers(tmp_path, ["--simulator", "liggghts", "--setup", "17", "--law", "linear"])
    hang = tmp_path / "hung-in"
    try:
        proc = w.start(hang=hang)
        wait_for(hang.exists, 120, "the run to start a job")
        jobdir = Path(hang.read_text().strip())
        assert (jobdir / CLAIM_FILE).exists()
        os.killpg(proc.pid, signal.SIGTERM)
        rc, _, stderr = w.finish(proc, 60)
    finally:
        w.kill_all()
    assert rc == 130 and "cohesion-study: interrupted" in stderr, stderr
    assert "Traceback" not in stderr
    assert not [p for p in w.out.rglob(f"*{CLAIM_FILE}*")]
    assert not (jobdir / RESULTS_FILE).exists()


@pytest.mark.liggghts
def test_full_disk_names_the_job_and_path_and_leaves_it_not_run(tmp_path, monkeypatch, capsys):
    """The record of a real LIGGGHTS job cannot be written (ENOSPC, raised on purpose in
    the pool's forked workers): exit 4, one line naming the job, the path and the space
    the jobs left need; the jobs are not run (no record, the directory as prepared), and
    a run after the space is back finishes them."""
    from comparison import cli, integrity
    from comparison.io import write_json_atomic

    study = tiny_study(tmp_path)
    out = tmp_path / "out"
    select = ["--simulator", "liggghts", "--setup", "17", "--law", "linear"]  # 2 jobs

    def full(path, obj):
        if Path(path).name == RESULTS_FILE:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        write_json_atomic(path, obj)

    monkeypatch.setattr(integrity, "write_json_atomic", full)
    code = cli.main(["run", str(study), "--out", str(out), "--jobs", "1", "--no-progress",
                     *select])
    captured = capsys.readouterr()
    assert code == 4, captured.out + captured.err
    errors = [line for line in captured.err.splitlines() if line.startswith("cohesion-study:")]
    assert len(errors) == 1, captured.err
    line = errors[0]
    m = re.match(r"cohesion-study: error: job (\w+): no space left on the device writing "
                 r"(\S+): No space left on device; 2 job\(s\) not run \(recorded as not run, "
                 r"not failed\); the 2 job\(s\) left need about ([0-9.]+) MB by the cost model",
                 line)
    assert m, line
    assert m.group(2) == str(out / m.group(1) / RESULTS_FILE)
    assert float(m.group(3)) > 0
    assert "0 run (0 ok, 0 failed), 2 not run (disk full)" in captured.out
    dirs = [d for d in out.iterdir() if (d / SETUP_FILE).exists()]
    assert len(dirs) == 2
    for d in dirs:  # as prepare left it: no record, no partial output, no claim
        assert sorted(p.name for p in d.iterdir()) == sorted([*INPUT_FILES, SETUP_FILE])
    monkeypatch.undo()
    assert cli.main(["run", str(study), "--out", str(out), "--jobs", "1", "--no-progress",
                     *select]) == 0
    assert "2 run (2 ok, 0 failed)" in capsys.readouterr().out
