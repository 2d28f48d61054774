"""Where the simulators live and how to call them (the *profile*).

Nothing here knows about setups or laws: it finds ``yade`` and ``liggghts``,
reports their versions and runs them as subprocesses with a timeout, their
output captured to a log file. Paths can be overridden with the environment
variables ``COHESION_STUDY_YADE`` and ``COHESION_STUDY_LIGGGHTS``.

This module is the one place that decides the environment a simulator starts
with (:func:`simulator_env`: threads, Open MPI settings, the package on
``PYTHONPATH``) and the arguments that keep YADE's servers on loopback
(:data:`YADE_LOOPBACK_ARGS`). Every command — ``run-job``, ``run`` (pool and
Dask), ``batch-table --run``, ``contact``, ``reproduce``, the benchmarks —
starts ``yade``, ``yade-batch`` and ``liggghts`` through :func:`run_yade`,
:func:`run_liggghts` or :func:`simulator_env`.

Debian's LIGGGHTS 3.8.0 links Open MPI 4.1.4 and, started without ``mpirun``,
becomes an MPI singleton: by default it listens on TCP 1024+ on all interfaces
(IPv4 and IPv6) and spawns an ``orted`` that opens two more ports on 0.0.0.0
and [::]. :data:`MPI_LOOPBACK_ENV` (``ess_singleton_isolated``: no ``orted``,
no out-of-band listener; ``btl=self,vader``: shared memory only, no TCP
transport) makes a serial run open no listening socket at all. An isolated
singleton's session directory is the same for every one of them
(``/tmp/ompi.<host>.<uid>/jf.0/1``): the first to end removes it while another
starts, whose ``MPI_Init`` then fails ("A call to mkdir was unable to create the
desired directory", seen with two writers on one campaign), so each LIGGGHTS
process gets its own session tree (:func:`own_mpi_session`). Setting
``COHESION_STUDY_MPI=system`` keeps Open MPI's own settings instead (for a
cluster user who runs LIGGGHTS across nodes and accepts those listeners).
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from comparison.config.errors import InputError, SimulationFailed

#: Directory that contains the ``comparison`` package; put on YADE's
#: ``PYTHONPATH`` so scripts running inside ``yade`` can import it.
PACKAGE_PARENT = Path(__file__).resolve().parent.parent
#: Default wall-time limit of one job's simulator run (``run --timeout``): 6 h.
JOB_TIMEOUT = 6 * 3600.0
#: The YADE-side scripts shipped with the repository.
YADE_SCRIPTS = PACKAGE_PARENT / "yade_scripts"
#: Open MPI's switch of a singleton without ``orted`` (the MCA ``ess_singleton_isolated``).
MPI_ISOLATED_VARIABLE = "OMPI_MCA_ess_singleton_isolated"
#: Open MPI settings for every simulator process: a serial singleton that
#: listens nowhere (no ``orted``, no TCP out-of-band or transport sockets).
MPI_LOOPBACK_ENV = {MPI_ISOLATED_VARIABLE: "1", "OMPI_MCA_btl": "self,vader"}
#: Open MPI's base of its session directory tree (the MCA parameter ``orte_tmpdir_base``).
MPI_SESSION_BASE_VARIABLE = "OMPI_MCA_orte_tmpdir_base"
#: ``COHESION_STUDY_MPI=system`` keeps the caller's (Open MPI's default) MPI settings.
MPI_MODE_VARIABLE = "COHESION_STUDY_MPI"
#: ``yade`` arguments that bind its Python prompt and info servers to 127.0.0.1.
YADE_LOOPBACK_ARGS = ("-L", "comparison.yade.loopback")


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


def mpi_mode(env: Mapping[str, str] | None = None) -> str:
    """``loopback`` (default) or ``system``, from ``COHESION_STUDY_MPI``; InputError otherwise."""
    mode = (os.environ if env is None else env).get(MPI_MODE_VARIABLE, "") or "loopback"
    if mode not in ("loopback", "system"):
        raise InputError(f"environment variable {MPI_MODE_VARIABLE}={mode!r} is not "
                         "allowed; allowed: loopback, system",
                         fix=f"unset {MPI_MODE_VARIABLE} (loopback only) or set it to system")
    return mode


def simulator_env(name: str, threads: int = 1,
                  base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment ``yade``, ``yade-batch`` or ``liggghts`` is started with.

    ``base`` (default ``os.environ``) plus: ``OMP_NUM_THREADS=threads``, the
    package on ``PYTHONPATH`` (scripts inside ``yade`` import it) and
    :data:`MPI_LOOPBACK_ENV`, unless ``COHESION_STUDY_MPI=system`` is set.
    """
    if name not in ("yade", "yade-batch", "liggghts"):
        raise ValueError(f"unknown simulator {name!r}")
    if not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"threads must be an integer >= 1 (got {threads!r})")
    env = dict(os.environ if base is None else base)
    env["OMP_NUM_THREADS"] = str(threads)
    if name != "liggghts":
        env["PYTHONPATH"] = os.pathsep.join(
            [str(PACKAGE_PARENT), *filter(None, [env.get("PYTHONPATH")])]
        )
    if mpi_mode(env) == "loopback":
        env.update(MPI_LOOPBACK_ENV)
    return env


@functools.cache
def version(name: str) -> str:
    """Version string of a simulator, e.g. ``'2023.02a'`` or ``'3.8.0'``."""
    exe = executable(name)
    # a scratch working directory: `liggghts -h` would leave a log.liggghts behind
    with tempfile.TemporaryDirectory(prefix="cohesion-study-version-") as cwd:
        if name == "yade":
            out = subprocess.run([exe, "--version"], capture_output=True, text=True,
                                 timeout=120, cwd=cwd, env=simulator_env(name),
                                 stdin=subprocess.DEVNULL)
            m = re.search(r"Yade version:\s*(\S+)", out.stdout + out.stderr)
        elif name == "liggghts":
            with own_mpi_session(simulator_env(name)) as env:
                out = subprocess.run([exe, "-h", "-log", "none"], capture_output=True,
                                     text=True, timeout=60, cwd=cwd, env=env,
                                     stdin=subprocess.DEVNULL)  # fmt: skip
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
    package_parent: Path | None = None,
) -> RunOutcome:
    """Run ``yade -n -x SCRIPT ARGS...`` in ``cwd`` with the package importable.

    ``-j threads`` sets YADE's OpenMP threads. Output goes to ``log``.
    ``package_parent``: another checkout whose ``comparison`` package YADE imports
    instead of this one (first on ``PYTHONPATH``; ``bench/callback_exactness.py``).
    """
    # -L: bind YADE's remote Python prompt and info servers to loopback only
    cmd = [executable("yade"), "-n", *YADE_LOOPBACK_ARGS, "-j", str(threads),
           "-x", str(script), *args]
    env = simulator_env("yade", threads)
    if package_parent is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(package_parent), env["PYTHONPATH"]])
    return _run(cmd, cwd, log, timeout, env)


@contextmanager
def own_mpi_session(env: Mapping[str, str]) -> Iterator[dict[str, str]]:
    """``env`` with its own MPI session tree for an isolated singleton, for the block.

    The tree is a new directory under ``env``'s ``OMPI_MCA_orte_tmpdir_base`` (or the
    system's temporary directory), removed after the block. With Open MPI's own settings
    (``COHESION_STUDY_MPI=system``: an ``orted`` per process, session directories apart)
    it is ``env`` unchanged.
    """
    if env.get(MPI_ISOLATED_VARIABLE) != MPI_LOOPBACK_ENV[MPI_ISOLATED_VARIABLE]:
        yield dict(env)
        return
    parent = env.get(MPI_SESSION_BASE_VARIABLE) or None
    with tempfile.TemporaryDirectory(prefix="cohesion-study-mpi-", dir=parent) as base:
        yield {**env, MPI_SESSION_BASE_VARIABLE: base}


def run_liggghts(deck: Path, cwd: Path, *, log: Path, timeout: float = 3600.0) -> RunOutcome:
    """Run ``liggghts -in DECK`` in ``cwd``; screen output goes to ``log``.

    LIGGGHTS's own log file is disabled by the deck or written next to it; we
    use ``-screen`` redirected through stdout (``-screen none`` makes Debian's
    LIGGGHTS 3.8.0 segfault when a mesh is read). The process starts with
    :func:`simulator_env`: a serial MPI singleton that listens on no port, with its
    own MPI session directory (:func:`own_mpi_session`).
    """
    # LIGGGHTS block-buffers stdout into a file and an MPI abort discards the
    # buffer (the ERROR line is lost): stdbuf makes it line-buffered.
    stdbuf = shutil.which("stdbuf")
    cmd = [*([stdbuf, "-oL"] if stdbuf else []), executable("liggghts"), "-in", str(deck),
           "-log", "none"]
    with own_mpi_session(simulator_env("liggghts", 1)) as env:
        return _run(cmd, cwd, log, timeout, env)


@functools.cache
def git_commit() -> str | None:
    """Commit of the package's checkout (``+dirty`` when modified), None outside git."""
    try:
        head = subprocess.run(["git", "-C", str(PACKAGE_PARENT), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=10)
        if head.returncode != 0:
            return None
        # --no-optional-locks: concurrent writers (and a status killed by the timeout)
        # must not take, or leave behind, the checkout's index.lock
        dirty = subprocess.run(["git", "--no-optional-locks", "-C", str(PACKAGE_PARENT),
                                "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
        return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None
