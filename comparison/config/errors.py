"""Graded errors: the CLI turns each into a one-line message and an exit code.

* :class:`InputError` — bad user input (a config, a scenario, a path): exit 2,
  the message names the file, the line where known, the key and the fix.
* :class:`SimulationFailed` — a simulator ran and did not produce a result.
* :class:`ReadError` — an output file that cannot be parsed.
"""

from __future__ import annotations


class CohesionStudyError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(CohesionStudyError):
    """Bad input: names the file, the line, the key and what is allowed.

    Parameters
    ----------
    message:
        What is wrong, e.g. ``"must be > 0 (got -1.0)"``.
    file:
        The file the value came from, if any.
    key:
        Dotted path of the offending key, e.g. ``"setups[3].tolerance"``.
    line:
        1-based line number in ``file`` where known.
    fix:
        What to do about it, e.g. ``"use a positive length in metres"``.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        key: str | None = None,
        line: int | None = None,
        fix: str | None = None,
    ) -> None:
        self.message = message
        self.file = file
        self.key = key
        self.line = line
        self.fix = fix
        super().__init__(self.render())

    def render(self) -> str:
        """One line: ``FILE:LINE: key 'KEY': MESSAGE (fix: FIX)``."""
        where = ""
        if self.file:
            where = self.file if self.line is None else f"{self.file}:{self.line}"
            where += ": "
        key = f"key '{self.key}': " if self.key else ""
        fix = f" (fix: {self.fix})" if self.fix else ""
        return f"{where}{key}{self.message}{fix}"


class SimulationFailed(CohesionStudyError):
    """A simulator run ended without a valid result; ``reason`` says why."""

    def __init__(self, reason: str, *, log: str | None = None) -> None:
        self.reason = reason
        self.log = log
        super().__init__(reason)

    def line(self) -> str:
        """The reason's first line and the log: what a command prints of it."""
        first = self.reason.strip().splitlines()[0] if self.reason.strip() else "failed"
        return first + (f" (log: {self.log})" if self.log else "")


class ReadError(CohesionStudyError):
    """An output file is missing or cannot be parsed."""
