"""The ``cohesion-study`` command line.

Every subcommand lives in its own module and registers itself through an
``add_parser(subparsers)`` function that sets ``func`` on its parser; ``func``
takes the parsed arguments and returns an exit code. Every error ends in one
``cohesion-study: error: ...`` line on stderr, without a traceback:
:class:`comparison.config.errors.InputError` (and an unusable path) exits 2, a
simulator that failed (:class:`comparison.config.errors.SimulationFailed`, with its
log's path) exits 1.

Exit codes (docs/reference/exit-codes.md):
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from collections.abc import Sequence

from comparison import __version__
from comparison.commands.common import (  # noqa: F401  (cli.EXIT_* are the exit codes)
    EXIT_BROKEN_PIPE,
    EXIT_FAILED,
    EXIT_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NO_SPACE,
    EXIT_OK,
    EXIT_UNSTABLE,
    HelpFormatter,
)
from comparison.config.errors import CohesionStudyError, InputError, SimulationFailed


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    from comparison.commands import campaign, contact, frozen, hold, spread, study

    parser = argparse.ArgumentParser(
        prog="cohesion-study",
        description="Comparative DEM studies of cohesive powders in YADE and LIGGGHTS.",
        epilog="exit codes: 0 ok; 1 a job or simulation failed, or a reproduction "
        "mismatched; 2 bad input (file, option, path, tampered job directory); 3 a "
        "result flagged unstable; 4 no space left on the device (or quota); 130 "
        "interrupted; 141 output pipe closed",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    from comparison.commands import converge  # `converge` (its own module)

    converge.add_parser(sub)
    study.add_parsers(sub)
    contact.add_parser(sub)
    campaign.add_parsers(sub)
    frozen.add_parser(sub)
    hold.add_parser(sub)
    spread.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        from comparison.simulators import mpi_mode

        mpi_mode()  # a bad COHESION_STUDY_MPI is an input error before anything runs
        code = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except InputError as err:
        return _error(err.render(), EXIT_INPUT)
    except SimulationFailed as err:
        return _error(err.line(), EXIT_FAILED)
    except CohesionStudyError as err:
        return _error(str(err), EXIT_FAILED)
    except BrokenPipeError:
        # the reader went away (`| head`): stop quietly, as `cat` would
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except OSError:
            pass
        return EXIT_BROKEN_PIPE
    except OSError as err:
        # a path that cannot be read or written (permissions, a file in the way, disk full)
        where = f"{err.filename}: " if err.filename else ""
        if err.errno in (errno.ENOSPC, errno.EDQUOT):
            return _error(f"{where}{err.strerror or err}: free space there and run again",
                          EXIT_NO_SPACE)
        return _error(f"{where}{err.strerror or err}", EXIT_INPUT)
    except KeyboardInterrupt:
        print("cohesion-study: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _error(message: str, code: int) -> int:
    print(f"cohesion-study: error: {message}", file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
