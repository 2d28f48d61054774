"""Where the simulators live and how to call them (the *profile*).

Nothing here knows about setups or laws: it finds ``yade`` and ``liggghts``,
reports their versions and runs them as subprocesses with a timeout, their
output captured to a log file. Paths can be overridden with the environment
variables ``COHESION_STUDY_YADE`` and ``COHESION_STUDY_LIGGGHTS``.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from comparison.errors import SimulationFailed

#: Directory that contains the ``comparison`` package; put on YADE's
#: ``PYTHONPATH`` so scripts running inside ``yade`` can import it.
PACKAGE_PARENT = Path(__file__).resolve().parent.parent
#: The YADE-side scripts shipped with the repository.
YADE_SCRIPTS = PACKAGE_PARENT / "yade_scripts"


@dataclass(frozen=True)
class RunOutcome:
    """What a finished subprocess left behind."""

    returncode: int
    wall_time: float
    log: Path


def executable(name: str) -> str:
    """Absolute path of ``yade`` or ``liggghts``; raises :class:`SimulationFailed`."""
    env = os.environ.get(f"COHESION_STUDY_{name.upper()}")
    found = env or shutil.which(name)
    if not found:
        raise SimulationFailed(
            f"{name} not found on PATH; install it with `make install` "
            f"(Debian package '{name}') or set COHESION_STUDY_{name.upper()}"
        )
    return found


@functools.cache
def version(name: str) -> str:
    """Version string of a simulator, e.g. ``'2023.02a'`` or ``'3.8.0'``."""
    exe = executable(name)
    if name == "yade":
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=120)
        m = re.search(r"Yade version:\s*(\S+)", out.stdout + out.stderr)
    elif name == "liggghts":
        out = subprocess.run([exe, "-h"], capture_output=True, text=True, timeout=60)
        m = re.search(r"LIGGGHTS-PUBLIC\s+([0-9.]+)", out.stdout + out.stderr)
    else:
        raise ValueError(f"unknown simulator {name!r}")
    if not m:
        raise SimulationFailed(f"could not read the version of {exe}")
    return m.group(1)


def _run(cmd: list[str], cwd: Path, log: Path, timeout: float, env: dict[str, str]) -> RunOutcome:
    import time

    start = time.perf_counter()
    with open(log, "w") as fh:
        try:
            proc = subprocess.run(
                cmd, cwd=cwd, stdout=fh, stderr=subprocess.STDOUT, timeout=timeout, env=env,
                stdin=subprocess.DEVNULL,
            )
            rc = proc.returncode
        except subprocess.TimeoutExpired:
            fh.write(f"\n[cohesion-study] timeout after {timeout} s\n")
            raise SimulationFailed(f"timeout after {timeout:g} s", log=str(log)) from None
    return RunOutcome(rc, time.perf_counter() - start, log)


def run_yade(
    script: Path,
    args: list[str],
    cwd: Path,
    *,
    log: Path,
    timeout: float = 3600.0,
    threads: int = 1,
) -> RunOutcome:
    """Run ``yade -n -x SCRIPT ARGS...`` in ``cwd`` with the package importable.

    ``-j threads`` sets YADE's OpenMP threads. Output goes to ``log``.
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(PACKAGE_PARENT), *filter(None, [env.get("PYTHONPATH")])]
    )
    env["OMP_NUM_THREADS"] = str(threads)
    # -L: bind YADE's remote Python prompt and info servers to loopback only
    cmd = [executable("yade"), "-n", "-L", "comparison.yade_loopback", "-j", str(threads),
           "-x", str(script), *args]
    return _run(cmd, cwd, log, timeout, env)


def run_liggghts(deck: Path, cwd: Path, *, log: Path, timeout: float = 3600.0) -> RunOutcome:
    """Run ``liggghts -in DECK`` in ``cwd``; screen output goes to ``log``.

    LIGGGHTS's own log file is disabled by the deck or written next to it; we
    use ``-screen`` redirected through stdout (``-screen none`` segfaults when a
    mesh is read, see ENGINE-FACTS.md).
    """
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    # LIGGGHTS block-buffers stdout into a file and an MPI abort discards the
    # buffer (the ERROR line is lost): stdbuf makes it line-buffered.
    stdbuf = shutil.which("stdbuf")
    cmd = [*([stdbuf, "-oL"] if stdbuf else []), executable("liggghts"), "-in", str(deck),
           "-log", "none"]
    return _run(cmd, cwd, log, timeout, env)
