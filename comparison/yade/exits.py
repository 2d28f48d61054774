"""How a YADE script of the study ends, and how the harness reads that end from its log.

Inside ``yade``, :func:`run_script` runs a script's ``main``: a :class:`InputProblem`
prints ``[PROG] ERROR (input): ...`` and exits :data:`comparison.formats.EXIT_INPUT`,
a :class:`NonFinite` prints ``[PROG] ERROR (NaN): ...`` and exits
:data:`comparison.formats.EXIT_NAN`, any other exception ends the run with YADE's
status 1 and its traceback in the log. On the harness side :func:`failure_reason`
turns that log and exit status into the one-line reason of a failed run.
Standard library only.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable
from pathlib import Path

from comparison.formats import EXIT_INPUT, EXIT_NAN

#: The ``[PROG]`` prefixes of the scripts' own lines (``yade_scripts/``).
PROGRAMS = ("compaction", "frozen", "contact")
_ERROR_LINE = re.compile(
    rf"\[(?:{'|'.join(PROGRAMS)})\] ERROR(?: \([^)]*\))?: ([^\n]*)"
)
_EXCEPTION_LINE = re.compile(r"^(?:\w+\.)*\w*(?:Error|Exception|Interrupt)\b[^\n]*", re.M)
#: What each exit status of a script means.
EXIT_KINDS = {EXIT_NAN: "non-finite state (NaN)", EXIT_INPUT: "bad input"}


class InputProblem(Exception):
    """A problem with the job directory or the options (exit ``EXIT_INPUT``)."""


class NonFinite(Exception):
    """The state became NaN/inf (exit ``EXIT_NAN``)."""


def run_script(prog: str, main: Callable[[list[str]], None], argv: list[str]) -> None:
    """Run ``main(argv)`` inside ``yade``: return when it succeeds, exit when it fails.

    :class:`InputProblem` and :class:`NonFinite` end the run with an error line and
    their exit code; other exceptions propagate (YADE prints the traceback, status 1).
    YADE's temporary directory is removed in any case.
    """
    try:
        main(argv)
    except InputProblem as err:
        print(f"[{prog}] ERROR (input): {err}", flush=True)
        sys.exit(EXIT_INPUT)
    except NonFinite as err:
        print(f"[{prog}] ERROR (NaN): {err}", flush=True)
        sys.exit(EXIT_NAN)
    finally:
        remove_yade_tmpdir()


def remove_yade_tmpdir() -> None:
    """YADE 2023.02a leaves its (empty) /tmp/yade-XXXXXX directory behind: remove it."""
    from yade import O

    try:
        os.rmdir(os.path.dirname(O.tmpFilename()))
    except OSError:
        pass


def failure_reason(log: Path, returncode: int) -> str:
    """A one-line reason from a script's log and exit status.

    ``KIND: DETAIL``: the kind from the exit status (:data:`EXIT_KINDS`, else ``yade
    exited with status N``), the detail from the last ``[PROG] ERROR`` line of the
    log, else its last Python exception line.
    """
    text = log.read_text(errors="replace") if log.exists() else ""
    m = _ERROR_LINE.findall(text)
    if m:
        detail = m[-1]
    else:
        exc = _EXCEPTION_LINE.findall(text)
        detail = exc[-1] if exc else "no error message in the log"
    kind = EXIT_KINDS.get(returncode, f"yade exited with status {returncode}")
    return f"{kind}: {detail}"
