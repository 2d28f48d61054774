"""The ``cohesion-study`` command line.

Every subcommand lives in its own module and registers itself through an
``add_parser(subparsers)`` function that sets ``func`` on its parser; ``func``
takes the parsed arguments and returns an exit code. Errors derived from
:class:`comparison.errors.InputError` print one line on stderr and exit 2,
without a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from comparison import __version__
from comparison.errors import InputError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    from comparison.commands import campaign, contact, frozen, study

    parser = argparse.ArgumentParser(
        prog="cohesion-study",
        description="Comparative DEM studies of cohesive powders in YADE and LIGGGHTS.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    study.add_parsers(sub)
    contact.add_parser(sub)
    campaign.add_parsers(sub)
    frozen.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except InputError as err:
        print(f"cohesion-study: error: {err.render()}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("cohesion-study: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
