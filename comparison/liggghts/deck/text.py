"""Deck text: exact numbers, jinja2 templates, the rendered files written.

Every number of a deck is formatted here, in Python, with :func:`fmt` (``repr`` of the
float: the shortest text that reads back as the same double), so a deck carries the
exact values of the setup. Templates (``comparison/templates/*.j2``) hold no logic
beyond loops over lists of lines prepared in Python; they are rendered with
:class:`jinja2.StrictUndefined`, so a missing value is an error, never an empty string.
A deck is rendered in memory as ``{filename: contents}`` and written by
:func:`write_files`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import jinja2
import numpy as np

from comparison.io import write_text_atomic

TEMPLATES_DIR = Path(__file__).resolve().parents[2] / "templates"


def fmt(value: float | int) -> str:
    """Exact text of a number for a deck: ``repr`` of a float, ``str`` of an int.

    ``repr`` is the shortest decimal string that reads back (C ``atof``, as LIGGGHTS
    parses its input) as the same double, e.g. ``0.01``, ``1e-07``, ``48000000000.0``.
    Non-finite values and booleans are refused.
    """
    if isinstance(value, bool):
        raise TypeError(f"refusing to format a bool ({value!r}) as a number")
    if isinstance(value, int | np.integer):
        return str(int(value))
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"refusing to write a non-finite number ({x!r}) into a deck")
    return repr(x + 0.0)  # + 0.0 turns -0.0 into 0.0


def fmt_seq(values: Sequence[float | int]) -> str:
    """Space-separated :func:`fmt` of every value."""
    return " ".join(fmt(v) for v in values)


# ------------------------------------------------------------------ templates


def environment() -> jinja2.Environment:
    """The jinja2 environment for ``comparison/templates``: strict, no autoescape."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES_DIR)),
        undefined=jinja2.StrictUndefined,
        autoescape=False,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


def render_template(name: str, **context: object) -> str:
    """Render template ``name`` with ``context``; undefined names raise."""
    return environment().get_template(name).render(**context)


def write_files(files: Mapping[str, str], directory: str | Path) -> list[Path]:
    """Write a rendered set ``{filename: contents}`` into ``directory`` (atomically).

    Returns the written paths in the mapping's order. File names must be plain
    names (no directories), so a rendered set cannot write outside ``directory``.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in files.items():
        if Path(name).name != name or name in ("", ".", ".."):
            raise ValueError(f"rendered file name must be a plain file name (got {name!r})")
        path = directory / name
        write_text_atomic(path, text)
        paths.append(path)
    return paths
