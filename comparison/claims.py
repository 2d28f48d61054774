"""Claims: one writer per job, however many ``run``\\ s share a campaign directory.

Before a writer runs a job it *claims* it: it creates ``JOBDIR/claim.json``
(:data:`comparison.layout.CLAIM_FILE`) exclusively, holding the writer's host, pid,
start time, a heartbeat and the limit after which a missing heartbeat means the
writer is gone. While the job runs a thread refreshes the heartbeat every
:func:`heartbeat_interval` seconds; when the job's record (``results.json``) is
written the claim is removed. A writer that finds a claim:

* skips the job when the claim's writer is live (:func:`gone` is None);
* takes the claim over when the writer is gone: its pid is not running on this
  host (or is another process now: its start time differs), or its heartbeat is
  older than the claim's ``stale_after`` (on another host; on this host too, for a
  writer that hangs). The takeover is recorded in the new claim (``took_over``).

How the file system is used (no ``flock``, which NFS does not carry reliably):

* a claim is written to a private temporary file and published with ``link(2)``,
  which fails when ``claim.json`` exists: atomic and exclusive on a local file
  system and on NFS v2 and later (an NFS reply lost on the way back is detected
  by the temporary file's link count, as ``lockfile`` libraries do);
* a heartbeat replaces the file with ``rename(2)`` (:func:`comparison.io.write_json_atomic`);
* a takeover is judged by one writer at a time: the one that creates the stale
  claim's takeover marker (``link(2)`` again) removes the claim if it still is the one
  it judged, then publishes its own claim like any writer (``link(2)``: if a new writer
  got there first, that one holds the job);
* times are wall-clock times of the writers' hosts: their clocks must agree to
  well within ``stale_after`` (NTP does), and host names must tell machines apart
  (containers sharing a host name must not share a pid namespace's numbers).
"""

from __future__ import annotations

import dataclasses
import datetime
import errno
import json
import os
import socket
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparison.config.errors import CohesionStudyError
from comparison.io import write_json_atomic
from comparison.layout import CLAIM_FILE

#: Seconds without a heartbeat after which a claim's writer counts as gone (default of
#: ``run --stale-after``). Each claim states its own limit; readers use that one.
STALE_AFTER = 300.0


def heartbeat_interval(stale_after: float) -> float:
    """Seconds between heartbeats: a tenth of the limit, between 0.2 s and 30 s."""
    return min(30.0, max(0.2, stale_after / 10))


class ClaimLost(CohesionStudyError):
    """The claim of a running job was taken over (its heartbeat had stopped too long)."""


@dataclass(frozen=True)
class Claim:
    """The content of a ``claim.json``."""

    token: str
    job_id: str
    host: str
    pid: int
    #: The writer (``host:pid`` of the ``run`` command) the job runs for.
    writer: str
    started: float
    heartbeat: float
    stale_after: float
    #: The holder's process start time (``/proc/PID/stat``), which tells a reused pid.
    pid_start: int | None = None
    #: The claim this one took over, with the reason (None: none).
    took_over: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-able, with readable times beside the Unix ones."""
        return {**dataclasses.asdict(self), "started_utc": iso(self.started),
                "heartbeat_utc": iso(self.heartbeat)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Claim:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    def describe(self) -> str:
        """``host pid N (writer host:pid) since TIME``."""
        return f"{self.host} pid {self.pid} (writer {self.writer}) since {iso(self.started)}"


def iso(t: float) -> str:
    """A Unix time as ISO 8601 UTC, to the second."""
    return datetime.datetime.fromtimestamp(t, datetime.UTC).isoformat(timespec="seconds")


def claim_path(jobdir: Path) -> Path:
    """``JOBDIR/claim.json``."""
    return Path(jobdir) / CLAIM_FILE


def read_claim(jobdir: Path) -> Claim | None:
    """The claim on a job, None when it has none.

    A file that is not a claim (edited, foreign) is read as a claim of nobody whose
    heartbeat is the file's modification time, so it goes stale after the default limit.
    """
    path = claim_path(jobdir)
    try:
        text = path.read_text()
        mtime = path.stat().st_mtime
    except FileNotFoundError:
        return None
    try:
        return Claim.from_dict(json.loads(text))
    except (json.JSONDecodeError, TypeError, AttributeError):
        return Claim("", Path(jobdir).name, "?", 0, "?", mtime, mtime, STALE_AFTER)


def _process_start(pid: int) -> int | None:
    """A process's start time in clock ticks since boot (Linux), None elsewhere."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])


def _process_state(pid: int) -> str | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None


def pid_alive(pid: int) -> bool:
    """Whether ``pid`` runs on this host (a zombie does not)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        pass
    return _process_state(pid) not in ("Z", "X")


def gone(claim: Claim, now: float | None = None) -> str | None:
    """Why a claim's writer is gone, or None while it is live (module doc)."""
    now = time.time() if now is None else now
    if claim.host == socket.gethostname():
        if not pid_alive(claim.pid):
            return f"pid {claim.pid} is not running on {claim.host}"
        start = _process_start(claim.pid)
        if claim.pid_start is not None and start is not None and start != claim.pid_start:
            return f"pid {claim.pid} on {claim.host} is another process now"
    age = now - claim.heartbeat
    if age > claim.stale_after:
        return f"no heartbeat for {age:.0f} s (limit {claim.stale_after:g} s)"
    return None


def held_live(jobdir: Path) -> bool:
    """Whether a live writer holds the job now (its files may be changing)."""
    claim = read_claim(jobdir)
    return claim is not None and gone(claim) is None


def _publish(path: Path, claim: Claim) -> bool:
    """Create ``path`` holding ``claim`` unless it exists (link(2), module doc)."""
    return _create(path, json.dumps(claim.as_dict(), indent=2, sort_keys=True) + "\n",
                   claim.token)


def _create(path: Path, text: str, token: str) -> bool:
    """Create ``path`` with ``text`` unless it exists: a private temporary file, then
    ``link(2)``, which fails when ``path`` exists."""
    tmp = path.with_name(f".{path.name}.{token}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        try:
            os.link(tmp, path)
        except FileExistsError:
            return False
        except OSError as err:
            if os.stat(tmp).st_nlink == 2:  # NFS: the link was made, its reply was lost
                return True
            if err.errno not in NO_HARD_LINKS:
                raise
            return _create_exclusive(path, text)
        return True
    finally:
        tmp.unlink(missing_ok=True)


#: link(2) errors of a file system without hard links (some FUSE and SMB mounts).
NO_HARD_LINKS = (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK)


def _create_exclusive(path: Path, text: str) -> bool:
    """Without hard links: ``O_CREAT | O_EXCL``, then the content. A reader that comes in
    between reads no claim in the file, which counts as live until the default limit."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    return True


def _take_over(path: Path, stale: Claim, token: str) -> bool:
    """Remove a stale claim, as the one writer that won its takeover marker.

    The marker (``.claim.json.<stale token>.takeover``, created exclusively) lets one
    writer at a time judge that claim; it removes the claim only if it still is the one
    judged stale. A marker older than the claim's limit (its taker died) is removed.
    """
    marker = path.with_name(f".{path.name}.{stale.token or 'unreadable'}.takeover")
    if not _create(marker, f"{socket.gethostname()} {os.getpid()}\n", token):
        try:
            if time.time() - marker.stat().st_mtime > stale.stale_after:
                marker.unlink(missing_ok=True)
        except FileNotFoundError:
            pass
        return False
    try:
        current = read_claim(path.parent)
        if current is None or current.token != stale.token:
            return False
        path.unlink(missing_ok=True)
        return True
    finally:
        marker.unlink(missing_ok=True)


class Holder:
    """A claim this process holds: refreshes its heartbeat in a thread until released."""

    def __init__(self, jobdir: Path, claim: Claim) -> None:
        self.jobdir = Path(jobdir)
        self.claim = claim
        self.lost: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True,
                                        name=f"heartbeat-{self.jobdir.name}")
        self._thread.start()

    def _beat(self) -> None:
        interval = heartbeat_interval(self.claim.stale_after)
        while not self._stop.wait(interval):
            current = read_claim(self.jobdir)
            if current is None or current.token != self.claim.token:
                self.lost = ("taken over by " + current.describe() if current
                             else "its claim file was removed")
                return
            self.claim = dataclasses.replace(self.claim, heartbeat=time.time())
            try:
                write_json_atomic(claim_path(self.jobdir), self.claim.as_dict())
            except OSError:  # a full disk, a server gone: the next beat tries again
                pass

    def check(self) -> None:
        """Raise :class:`ClaimLost` when another writer holds the job now."""
        current = read_claim(self.jobdir)
        if self.lost is None and (current is None or current.token != self.claim.token):
            self.lost = ("taken over by " + current.describe() if current
                         else "its claim file was removed")
        if self.lost:
            raise ClaimLost(f"job {self.jobdir.name}: claim lost ({self.lost})")

    def release(self) -> None:
        """Stop the heartbeat and remove the claim if it is still this one."""
        self._stop.set()
        self._thread.join()
        current = read_claim(self.jobdir)
        if current is not None and current.token == self.claim.token:
            claim_path(self.jobdir).unlink(missing_ok=True)

    def __enter__(self) -> Holder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def try_claim(jobdir: Path, writer: str, stale_after: float = STALE_AFTER) -> Holder | Claim:
    """Claim a job: a :class:`Holder` when this process got it, else the live claim
    that holds it (or the stale one another writer is taking over right now). A stale
    claim is taken over: the new claim's ``took_over`` is the old one, with the reason."""
    path = claim_path(jobdir)
    took_over: dict[str, Any] | None = None
    other: Claim | None = None
    for _ in range(50):
        now = time.time()
        claim = Claim(uuid.uuid4().hex, Path(jobdir).name, socket.gethostname(), os.getpid(),
                      writer, now, now, float(stale_after), _process_start(os.getpid()),
                      took_over)
        if _publish(path, claim):
            return Holder(jobdir, claim)
        other = read_claim(jobdir)
        if other is None:  # released between the two calls
            continue
        reason = gone(other)
        if reason is None:
            return other
        if _take_over(path, other, claim.token):
            took_over = {**other.as_dict(), "reason": reason}
        else:
            time.sleep(0.02)  # another writer is taking the same claim over
    other = read_claim(jobdir) or other
    if other is None:
        raise ClaimLost(f"job {Path(jobdir).name}: could not claim it in 50 attempts")
    return other


def this_writer() -> str:
    """``host:pid`` of this process: the writer a job is claimed for."""
    return f"{socket.gethostname()}:{os.getpid()}"
