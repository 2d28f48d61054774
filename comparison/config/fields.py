"""Schema fields: a dataclass field with its documentation, unit, default and check.

:func:`spec` makes the field; its metadata (``doc``, ``unit``, ``check``) is what
:mod:`comparison.config.schema` reports in errors and in the key reference. The checks
(:func:`positive`, :func:`in_range`, ...) take the converted value and return an error
message or None; :func:`all_of` chains them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

Check = Callable[[Any], str | None]


def spec(
    doc: str,
    *,
    unit: str = "",
    check: Check | None = None,
    default: Any = dataclasses.MISSING,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with documentation, unit and validation."""
    meta = {"doc": doc, "unit": unit, "check": check}
    if default is not dataclasses.MISSING:
        return dataclasses.field(default=default, metadata=meta)
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(metadata=meta)


def positive(value: Any) -> str | None:
    """Check: every number in ``value`` is > 0."""
    for v in _numbers(value):
        if not v > 0:
            return f"must be > 0 (got {v!r})"
    return None


def non_negative(value: Any) -> str | None:
    """Check: every number in ``value`` is >= 0."""
    for v in _numbers(value):
        if not v >= 0:
            return f"must be >= 0 (got {v!r})"
    return None


def in_range(lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> Check:
    """Check: ``lo <= value <= hi`` (bounds optionally open)."""

    def check(value: Any) -> str | None:
        for v in _numbers(value):
            ok_lo = v > lo if lo_open else v >= lo
            ok_hi = v < hi if hi_open else v <= hi
            if not (ok_lo and ok_hi):
                lb = "(" if lo_open else "["
                hb = ")" if hi_open else "]"
                return f"must be in {lb}{lo:g}, {hi:g}{hb} (got {v!r})"
        return None

    return check


def non_empty(value: Any) -> str | None:
    """Check: a list or mapping with at least one entry."""
    return None if len(value) > 0 else "must not be empty"


def unique(value: Any) -> str | None:
    """Check: a list without repeated entries."""
    seen = set()
    for v in value:
        if v in seen:
            return f"must not repeat entries (got {v!r} twice)"
        seen.add(v)
    return None


def all_of(*checks: Check) -> Check:
    """Check: every check passes (first failure reported)."""

    def check(value: Any) -> str | None:
        for c in checks:
            msg = c(value)
            if msg:
                return msg
        return None

    return check


def _numbers(value: Any) -> list[float]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return [value]
    if isinstance(value, list | tuple):
        return [x for v in value for x in _numbers(v)]
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    return []
