"""The CLI reference page, written from the argparse parser itself so that it cannot drift.

``reference/cli.md`` holds the marker ``<!-- cli-reference -->``; at build time it is
replaced by one section per subcommand with the text of ``cohesion-study COMMAND --help``
(:func:`comparison.cli.build_parser`), at a fixed width.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

MARKER = "<!-- cli-reference -->"
PAGE = "reference/cli"
WIDTH = "88"


def cli_markdown() -> str:
    """Every subcommand's ``--help`` as markdown sections, in the parser's order."""
    from comparison.cli import build_parser

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH  # argparse wraps at $COLUMNS
    try:
        parser = build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parts = ["## cohesion-study", "", "```text", parser.format_help().rstrip(), "```", ""]
        for name, command in sub.choices.items():
            parts += [f"## {name}", "", "```text", command.format_help().rstrip(), "```", ""]
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(parts)


def _source_read(_app: Any, docname: str, source: list[str]) -> None:
    if docname == PAGE:
        if MARKER not in source[0]:
            raise ValueError(f"{PAGE}.md lost its marker {MARKER}")
        source[0] = source[0].replace(MARKER, cli_markdown())


def setup(app: Any) -> dict[str, Any]:
    """The Sphinx extension."""
    app.connect("source-read", _source_read)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
