"""yade-batch tables: many YADE jobs, one ``yade-batch`` run.

:func:`write_batch_table` writes a parameter table for prepared YADE job
directories; each line runs ``yade_scripts/compaction.py`` on one job, which
reads its line with ``readParamsFromTable`` and leaves the same raw output as
:mod:`comparison.yade_backend.compaction` (``JOBDIR/raw/...``). Run it with Debian's
``yade-batch`` (2023.02a)::

    yade-batch --executable='/usr/bin/yade -L comparison.yade.loopback' \\
        --job-threads=1 -j 2 --disable-pynotify --plot-update=0 \\
        --log '@/yade.log' OUT/yade-batch.table yade_scripts/compaction.py

or, better, with :func:`run_batch` (the same command through a launcher that
binds yade-batch's HTTP status page to 127.0.0.1, see below).
``--job-threads`` is the OpenMP threads per job (the table's
``!OMP_NUM_THREADS`` column overrides it per line), ``-j`` how many cores
yade-batch fills at once, ``--log '@/yade.log'`` puts each job's log into its
job directory (``@`` is replaced by the ``description`` column, which is the
absolute job directory). yade-batch runs each line as
``YADE_BATCH=TABLE:LINE yade-double --threads=N --nice=10 -x SCRIPT > LOG``
from its own working directory; the table and the job directories are given
as absolute paths, so the working directory does not matter. Afterwards
:func:`batch_results` turns each job directory's raw output into ``results.json``
(as :func:`comparison.backends.run_job` would; failed jobs get their reason).
yade-batch's own exit status is 0 whatever its jobs did.

The table format (``yade.utils.TableParamReader``): the first non-blank line
holds the column names, every further line one job; columns are separated by
blanks and there is no quoting, so no value may contain whitespace or ``#``
(which starts a comment); values are Python expressions evaluated by the job
(strings quoted); ``=`` repeats the value above. A ``description`` column names
each job (log names, the status page). Columns starting with ``!`` are
environment variables: ``!OMP_NUM_THREADS`` (and ``!THREADS``, ``!EXEC``,
``!SCRIPT``, ``!AFFINITY``, ``!COUNT``) are understood, any other ``!VAR``
column crashes yade-batch 2023.02a with a NameError (``head``/``values`` are
undefined in its environment-variable branch).

Found in Debian's yade-batch 2023.02a (``/usr/bin/yade-batch``):

* it always starts an HTTP status page, ``HTTPServer(('', port))`` on the first
  free port from 9080, i.e. on *all* interfaces, with no authentication and a
  "stop job" link; no option turns it off (``--http-wait`` only keeps it alive
  after the jobs, ``--disable-pynotify`` concerns desktop notifications).
  :func:`run_batch` starts yade-batch through a launcher that makes that server
  bind 127.0.0.1;
* every job's ``yade`` also starts a Python prompt server (9000+, cookie of six
  letters of "yadesucks"; the non-localhost check in its ``setup`` does not stop
  ``handle``) and an XML-RPC info server (21000+), both on all interfaces, for
  the second or so until the script starts (seen by ``tests/test_loopback.py``).
  :func:`batch_command` therefore passes ``--executable='yade -L
  comparison.yade.loopback'`` (yade-batch runs ``EXECUTABLE --threads=N
  --nice=10 -x SCRIPT`` through the shell), which binds both to 127.0.0.1, and
  ``compaction.py`` closes them as its first action. yade-batch then finds no
  job info ("no info" on the status page); ``--plot-update=0`` keeps its
  plot thread from querying the closed server;
* without ``--log`` the job log is ``SCRIPT.DESCRIPTION.log`` next to where
  yade-batch runs; a description holding ``/`` then points into a missing
  directory and the job fails, hence ``--log '@/yade.log'``;
* a job's exit status is taken as 0 whenever its log contains
  "Yade: normal exit.", otherwise the shell status of the redirection.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from comparison.config.errors import InputError
from comparison.formats import MODES
from comparison.io import write_text_atomic
from comparison.layout import RAW_DIR, SETTLED_FILE, SETUP_FILE
from comparison.simulators import YADE_SCRIPTS, executable

TABLE_FILE = "yade-batch.table"
#: Columns of a table, in order.
COLUMNS = ("description", "jobdir", "mode", "initial_state", "vtk", "!OMP_NUM_THREADS")
SCRIPT = YADE_SCRIPTS / "compaction.py"
_UNSAFE = re.compile(r"[\s#'\"\\]")

#: Starts /usr/bin/yade-batch with its HTTP status page bound to 127.0.0.1.
#: (Executed in the real ``__main__``: YADE sets labels through ``__builtins__.NAME``,
#: which fails in a ``runpy`` namespace, where ``__builtins__`` is a dict.)
LOOPBACK_LAUNCHER = """\
import http.server, sys
class _Loopback(http.server.HTTPServer):
    def __init__(self, address, handler, *args, **kwargs):
        super().__init__(("127.0.0.1", address[1]), handler, *args, **kwargs)
http.server.HTTPServer = _Loopback
sys.argv = sys.argv[1:]
__file__ = sys.argv[0]
with open(__file__) as _fh:
    _code = compile(_fh.read(), __file__, "exec")
exec(_code)
"""


def _checked_path(path: Path, what: str) -> str:
    text = str(path)
    if _UNSAFE.search(text):
        raise InputError(
            f"{what} {text!r} contains whitespace, '#', a quote or a backslash, "
            "which a yade-batch table cannot hold",
            fix="move the job directories to a path without such characters",
        )
    return text


def _setup(jobdir: Path) -> dict[str, Any]:
    try:
        return json.loads((jobdir / SETUP_FILE).read_text())
    except FileNotFoundError:
        raise InputError(
            "not a prepared job directory (no setup.json)",
            file=str(jobdir),
            fix="run `cohesion-study prepare STUDY --out DIR` first",
        ) from None


def table_text(
    jobdirs: Iterable[Path],
    *,
    mode: str = "full",
    threads: int = 1,
    vtk: bool = False,
    initial_states: Sequence[Path | None] | None = None,
) -> str:
    """The table for ``jobdirs`` (absolute paths), in memory."""
    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r}; allowed: {', '.join(MODES)}")
    if not (isinstance(threads, int) and threads >= 1):
        raise InputError(f"threads must be an integer >= 1 (got {threads!r})")
    dirs = [Path(d).resolve() for d in jobdirs]
    if not dirs:
        raise InputError("no job directories given")
    if len(set(dirs)) != len(dirs):
        raise InputError("a job directory is listed twice")
    states = list(initial_states) if initial_states is not None else [None] * len(dirs)
    if len(states) != len(dirs):
        raise InputError("initial_states must have one entry per job directory")
    rows = [list(COLUMNS)]
    for d, state in zip(dirs, states, strict=True):
        setup = _setup(d)
        sim = setup["spec"]["simulator"]
        if sim != "yade":
            raise InputError(
                f"job {setup['job_id']} is a {sim} job, not a yade job",
                file=str(d / SETUP_FILE),
                key="spec.simulator",
            )
        if mode == "from_settled":
            state = Path(state).resolve() if state is not None else d / RAW_DIR / SETTLED_FILE
            state_expr = repr(_checked_path(state, "initial state"))
        elif state is not None:
            raise InputError("initial states are only used with mode from_settled")
        else:
            state_expr = "None"
        text = _checked_path(d, "job directory")
        rows.append([text, repr(text), repr(mode), state_expr, repr(bool(vtk)), str(threads)])
    lines = ["# yade-batch table written by comparison.campaigns.batch; run: see its module "
             "docstring"]
    lines += ["  ".join(r) for r in rows]
    return "\n".join(lines) + "\n"


def write_batch_table(
    jobdirs: Iterable[Path],
    out_dir: Path,
    *,
    mode: str = "full",
    threads: int = 1,
    vtk: bool = False,
    initial_states: Sequence[Path | None] | None = None,
) -> Path:
    """Write ``out_dir/yade-batch.table`` for YADE job directories; returns its path.

    Parameters
    ----------
    jobdirs:
        Prepared job directories (``cohesion-study prepare``) of simulator yade.
    out_dir:
        Where the table goes (created if missing).
    mode:
        ``full`` | ``settle`` | ``from_settled`` for every line.
    threads:
        OpenMP threads per job (``!OMP_NUM_THREADS``).
    vtk:
        Write VTK files into each ``JOBDIR/vtk/``.
    initial_states:
        With ``from_settled``: one settled state per job (None: ``JOBDIR/raw/settled.csv``).
    """
    out_dir = Path(out_dir)
    text = table_text(jobdirs, mode=mode, threads=threads, vtk=vtk, initial_states=initial_states)
    path = out_dir.resolve() / TABLE_FILE
    write_text_atomic(path, text)
    return path


def batch_command(
    table: Path, *, jobs: int = 1, job_threads: int = 1, loopback: bool = True
) -> list[str]:
    """argv that runs ``table`` with yade-batch (see the module docstring).

    Each job's ``yade`` gets :data:`comparison.simulators.YADE_LOOPBACK_ARGS`
    through ``--executable`` (yade-batch composes a shell command from it), so
    its Python prompt and info servers bind 127.0.0.1 from the start; with
    ``loopback`` the status page does too (:data:`LOOPBACK_LAUNCHER`).
    """
    from comparison.simulators import YADE_LOOPBACK_ARGS

    exe = shutil.which("yade-batch") or "/usr/bin/yade-batch"
    yade = " ".join(shlex.quote(a) for a in (executable("yade"), *YADE_LOOPBACK_ARGS))
    opts = [
        f"--executable={yade}",
        f"--job-threads={job_threads}",
        "-j",
        str(jobs),
        "--disable-pynotify",
        "--plot-update=0",
        "--log",
        "@/yade.log",
        str(Path(table).resolve()),
        str(SCRIPT),
    ]
    if not loopback:
        return [exe, *opts]
    with open(exe) as fh:
        shebang = fh.readline()
    interpreter = shebang[2:].strip() if shebang.startswith("#!") else "/usr/bin/python3"
    return [interpreter, "-c", LOOPBACK_LAUNCHER, exe, *opts]


def run_batch(
    table: Path,
    *,
    jobs: int = 1,
    job_threads: int = 1,
    log: Path | None = None,
    timeout: float | None = None,
) -> int:
    """Run a table with yade-batch (HTTP page on 127.0.0.1); returns its exit status.

    yade-batch's own output goes to ``log`` (default: next to the table). The
    jobs' logs are ``JOBDIR/yade.log``. The environment is
    :func:`comparison.simulators.simulator_env` (the package on ``PYTHONPATH``,
    the MPI settings), as for every simulator run.
    """
    from comparison.simulators import simulator_env

    executable("yade")  # fails with the install hint when YADE is missing
    table = Path(table).resolve()
    log = Path(log) if log is not None else table.with_suffix(".log")
    env = simulator_env("yade-batch", job_threads * jobs)
    with open(log, "w") as fh:
        proc = subprocess.run(
            batch_command(table, jobs=jobs, job_threads=job_threads),
            cwd=table.parent,
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            timeout=timeout,
        )
    return proc.returncode


def batch_results(jobdir: Path) -> dict[str, Any]:
    """results.json of a job that yade-batch ran, as run_job would write it; returned.

    The run info comes from ``raw/yade_run.json`` (``wall_time`` is the script's loop
    time, without YADE's start-up) and the job's exit status from the summary that
    yade-batch appends to ``JOBDIR/yade.log``. A failed or incomplete job gets a
    "failed" results.json with the reason, as with run_job.
    """
    from comparison import backends
    from comparison.config.errors import SimulationFailed
    from comparison.integrity import write_results
    from comparison.layout import YADE_LOG_FILE as LOG_FILE
    from comparison.layout import YADE_RUN_FILE as RUN_FILE
    from comparison.measure import results
    from comparison.simulators import version
    from comparison.yade.exits import failure_reason
    from comparison.yade_backend import compaction as yade_backend

    jobdir = Path(jobdir)
    setup = backends.load_setup(jobdir)
    log = jobdir / LOG_FILE
    info: dict[str, Any] = {
        "simulator_version": version("yade"),
        "log": str(log),
        "mode": "full",
        "runner": "yade-batch",
    }

    def measured() -> dict[str, Any]:
        text = log.read_text(errors="replace") if log.exists() else ""
        status = re.findall(r"^status\s*:\s*(-?\d+)", text, re.M)
        if not status:
            raise SimulationFailed(
                "yade-batch did not finish the job (no job summary in its log)", log=str(log)
            )
        rc = int(status[-1])
        if rc != 0:
            raise SimulationFailed(failure_reason(log, rc >> 8 or rc), log=str(log))
        missing = [f for f in yade_backend.expected_outputs("full") if not (jobdir / f).is_file()]
        if missing:
            raise SimulationFailed(f"no {', '.join(missing)}", log=str(log))
        run = json.loads((jobdir / results.RAW_DIR / RUN_FILE).read_text())
        info.update(
            wall_time=run["loop_wall_time"],
            n_steps=run["n_steps"],
            threads=run["threads"],
            mode=run["mode"],
        )
        backends.check_escapes(jobdir, setup)
        return results.measure(jobdir, setup, info)

    res = results.results_or_failure(jobdir, setup, info, measured)
    write_results(jobdir, res)
    return res


if __name__ == "__main__":  # pragma: no cover
    print(write_batch_table([Path(a) for a in sys.argv[1:-1]], Path(sys.argv[-1])))
