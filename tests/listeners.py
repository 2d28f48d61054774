"""Which sockets a process tree listens on, read from /proc while it runs.

:class:`Watch` polls every 50 ms: it walks the descendants of a root process
(parent ids from ``/proc/*/stat``), collects the socket inodes of their open
files (``/proc/PID/fd``) and matches them against the listening TCP sockets
(state ``0A`` in ``/proc/net/tcp`` and ``tcp6``) and the bound UDP sockets
(``/proc/net/udp``, ``udp6``). It also records every process it saw, so a
test can prove the simulator really ran while it watched.
"""

from __future__ import annotations

import ipaddress
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Listener:
    """One listening (TCP) or bound (UDP) socket of a watched process."""

    pid: int
    name: str
    proto: str
    address: str
    port: int

    @property
    def loopback(self) -> bool:
        """True when only this machine can reach it (127.0.0.0/8, ::1)."""
        ip = ipaddress.ip_address(self.address)
        if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
            ip = ip.ipv4_mapped
        return ip.is_loopback

    def __str__(self) -> str:
        host = f"[{self.address}]" if ":" in self.address else self.address
        return f"{self.name}[{self.pid}] {self.proto} {host}:{self.port}"


def _address(hexaddr: str) -> str:
    raw = bytes.fromhex(hexaddr)
    # /proc/net prints each 32-bit word in host (little-endian) order
    data = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    return str(ipaddress.ip_address(data))


def sockets() -> dict[int, tuple[str, str, int]]:
    """inode -> (proto, address, port) of every listening TCP and bound UDP socket."""
    out: dict[int, tuple[str, str, int]] = {}
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        try:
            lines = Path(f"/proc/net/{proto}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            local, state, inode = cols[1], cols[3], int(cols[9])
            hexaddr, hexport = local.split(":")
            port = int(hexport, 16)
            if (proto.startswith("tcp") and state != "0A") or port == 0 or inode == 0:
                continue
            out[inode] = (proto, _address(hexaddr), port)
    return out


def descendants(root: int) -> set[int]:
    """``root`` and every live process below it."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    found, todo = set(), [root]
    while todo:
        pid = todo.pop()
        if pid in found:
            continue
        found.add(pid)
        todo.extend(children.get(pid, []))
    return found


def _socket_inodes(pid: int) -> set[int]:
    inodes = set()
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return inodes
    for fd in fds:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    return inodes


def _name(pid: int) -> str:
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        comm = Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return "?"
    words = [os.path.basename(a.decode(errors="replace")) for a in argv[:6]
             if a and b"\n" not in a][:4]
    return comm if not words else f"{comm}({' '.join(words)})"


@dataclass
class Watch:
    """Poll the process tree of ``root`` in a thread until :meth:`stop`."""

    root: int
    interval: float = 0.05
    seen: dict[int, str] = field(default_factory=dict)
    found: set[Listener] = field(default_factory=set)
    polls: int = 0

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def start(self) -> Watch:
        self._thread.start()
        return self

    def __getstate__(self) -> dict[str, object]:
        """What it saw, without its thread (a stopped Watch shared by tests/shared.py)."""
        return {k: v for k, v in self.__dict__.items() if k not in ("_stop", "_thread")}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self.__post_init__()

    def stop(self) -> Watch:
        self._stop.set()
        self._thread.join()
        return self

    def __enter__(self) -> Watch:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def poll(self) -> None:
        """One look at the tree."""
        table = sockets()
        for pid in descendants(self.root):
            name = self.seen.get(pid) or _name(pid)
            self.seen[pid] = name
            for inode in _socket_inodes(pid):
                if inode in table:
                    self.found.add(Listener(pid, name, *table[inode]))
        self.polls += 1

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.poll()
            self._stop.wait(self.interval)

    def saw(self, word: str) -> bool:
        """Whether a process whose name or argv mentions ``word`` was seen."""
        return any(word in name for name in self.seen.values())

    def exposed(self) -> list[Listener]:
        """Listeners reachable from other machines."""
        return sorted((x for x in self.found if not x.loopback), key=str)
