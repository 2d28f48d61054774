"""Typed, validated conversion of loaded YAML into frozen dataclasses, and back.

A schema is a frozen dataclass whose fields carry metadata made by
:func:`comparison.config.fields.spec`: a documentation string, a unit and an optional
check. :func:`load` reads a file (:func:`comparison.config.located.load_yaml`) and
:func:`build` converts it. Supported field types: ``bool``, ``int``, ``float``,
``str``, ``Literal[...]``, ``X | None``, ``list[X]``, ``tuple[X, ...]``,
fixed-length ``tuple[X, Y, Z]``, ``dict[str, X]`` and nested schema
dataclasses. Unknown keys, missing keys and wrong types are errors; nothing is
filled in silently except a field's declared default.

Back to plain data: :func:`to_plain` (what a job's ``setup.json`` holds),
:func:`with_defaults` (plain data written before a key existed, resolved with the
key's declared default on read) and :func:`describe` (the key reference).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from comparison.config.errors import InputError
from comparison.config.located import Located, load_yaml

#: A 3-vector in a schema (a YAML list of three numbers).
Vector = tuple[float, float, float]


class FrozenDict(dict):
    """A read-only, hashable dict: mapping fields of frozen schema objects."""

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items())))

    def _readonly(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("schema mappings are read-only; build a new object instead")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _readonly  # type: ignore[assignment]



def type_name(tp: Any) -> str:
    """Human name of a schema type for error messages."""
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is str:
        return "a string"
    if tp is bool:
        return "true or false"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (types.UnionType, typing.Union):
        return " or ".join(type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if origin is list:
        return f"a list of {type_name(typing.get_args(tp)[0])}"
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {type_name(args[0])}"
        return f"a list of {len(args)} values"
    if origin is dict:
        return f"a mapping of names to {type_name(typing.get_args(tp)[1])}"
    if dataclasses.is_dataclass(tp):
        return f"a mapping with keys {', '.join(f.name for f in dataclasses.fields(tp))}"
    return str(tp)


def convert(tp: Any, value: Any, path: tuple[Any, ...], doc: Located) -> Any:
    """Convert a loaded YAML value to ``tp``, raising a located error."""
    origin = typing.get_origin(tp)
    wrong = f"must be {type_name(tp)} (got {_show(value)})"
    if dataclasses.is_dataclass(tp):
        return build(tp, value, path, doc)
    if origin in (types.UnionType, typing.Union):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        tagged = _discriminate(args, value, path, doc)
        if tagged is not None:
            return build(tagged, value, path, doc)
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return convert(a, value, path, doc)
            except InputError as err:
                errors.append(err)
        if len(errors) == 1:
            raise errors[0]
        raise doc.error(path, wrong)
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed or isinstance(value, bool):
            raise doc.error(path, f"unknown value {_show(value)}; allowed: "
                            + ", ".join(str(a) for a in allowed))
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise doc.error(path, wrong)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise doc.error(path, wrong)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise doc.error(path, wrong)
        if not math.isfinite(value):
            raise doc.error(path, f"must be a finite number (got {value!r})")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise doc.error(path, wrong)
        return value
    if origin is list or origin is tuple:
        if not isinstance(value, list):
            raise doc.error(path, wrong)
        args = typing.get_args(tp)
        if origin is list or (len(args) == 2 and args[1] is Ellipsis):
            items = [convert(args[0], v, (*path, i), doc) for i, v in enumerate(value)]
            return items if origin is list else tuple(items)
        if len(value) != len(args):
            raise doc.error(path, f"must have exactly {len(args)} values (got {len(value)})")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(convert(a, v, (*path, i), doc) for i, (a, v) in pairs)
    if origin is dict:
        if not isinstance(value, dict):
            raise doc.error(path, wrong)
        _key_t, val_t = typing.get_args(tp)
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise doc.error((*path, k), f"names must be strings (got {_show(k)})")
            out[k] = convert(val_t, v, (*path, k), doc)
        return FrozenDict(out)
    raise TypeError(f"unsupported schema type {tp!r}")  # programming error


def _discriminate(args: tuple, value: Any, path: tuple[Any, ...], doc: Located) -> type | None:
    """For a union of dataclasses told apart by a ``Literal`` key (e.g. ``shape``)."""
    classes = [a for a in args if dataclasses.is_dataclass(a)]
    if len(classes) < 2 or len(classes) != len([a for a in args if a is not type(None)]):
        return None
    tags: dict[str, dict[Any, type]] = {}
    for c in classes:
        for name, hint in typing.get_type_hints(c).items():
            if typing.get_origin(hint) is typing.Literal:
                for lit in typing.get_args(hint):
                    tags.setdefault(name, {})[lit] = c
    key = next((k for k, m in tags.items() if len(set(m.values())) == len(classes)), None)
    if key is None:
        return None
    if not isinstance(value, dict):
        raise doc.error(path, f"must be a mapping with a {key!r} key (got {_show(value)})")
    if key not in value:
        raise doc.error(path, f"missing required key {key!r}",
                        fix="one of " + ", ".join(map(str, tags[key])))
    if value[key] not in tags[key]:
        raise doc.error((*path, key), f"unknown value {_show(value[key])}; allowed: "
                        + ", ".join(map(str, tags[key])))
    return tags[key][value[key]]


def _show(value: Any) -> str:
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "nothing"
    return repr(value)


def build(cls: type, value: Any, path: tuple[Any, ...], doc: Located) -> Any:
    """Build schema dataclass ``cls`` from a loaded mapping."""
    if not isinstance(value, dict):
        raise doc.error(path, f"must be {type_name(cls)} (got {_show(value)})")
    hints = typing.get_type_hints(cls)
    # keyword-only (inherited) fields last, as in describe() and the constructor
    fields = {f.name: f for f in sorted(dataclasses.fields(cls), key=lambda f: bool(f.kw_only))
              if f.init}
    for key in value:
        if key not in fields:
            allowed = ", ".join(fields)
            raise doc.error((*path, key), f"unknown key {key!r}", fix=f"allowed keys: {allowed}")
    kwargs = {}
    for name, f in fields.items():
        fpath = (*path, name)
        if name not in value:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                doc_text = f.metadata.get("doc", "")
                unit = f.metadata.get("unit", "")
                raise doc.error(
                    fpath, f"missing required key {name!r}",
                    fix=f"add it: {doc_text}" + (f" [{unit}]" if unit else ""),
                )
            continue
        converted = convert(hints[name], value[name], fpath, doc)
        check = f.metadata.get("check")
        if check is not None:
            msg = check(converted)
            if msg:
                unit = f.metadata.get("unit", "")
                raise doc.error(fpath, msg, fix=f.metadata.get("doc", "") +
                                (f" [{unit}]" if unit else ""))
        kwargs[name] = converted
    return cls(**kwargs)


def load(cls: type, path: str | Path) -> tuple[Any, Located]:
    """Load ``path`` into schema dataclass ``cls``; returns it and the located doc."""
    doc = load_yaml(path)
    return build(cls, doc.data, (), doc), doc


def to_plain(obj: Any) -> Any:
    """A schema object as plain JSON-able data (dicts, lists, numbers, strings)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_plain(v) for v in obj]
    return obj


def with_defaults(cls: type, data: Mapping[str, Any]) -> dict[str, Any]:
    """Plain data of schema ``cls`` (as :func:`to_plain` wrote it) with the declared
    default of every key it lacks, as plain data; the keys it has are left as they are.

    A record written before a key existed (a job's ``setup.json``) is read as the
    schema's default says it ran; the record itself is not changed.
    """
    out = dict(data)
    for f in dataclasses.fields(cls):
        if not f.init or f.name in out:
            continue
        if f.default is not dataclasses.MISSING:
            out[f.name] = to_plain(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = to_plain(f.default_factory())
    return out


def describe(cls: type, indent: int = 0) -> str:
    """Markdown-ish reference of a schema: key, type, unit, doc, nested."""
    lines = []
    hints = typing.get_type_hints(cls)
    # keyword-only fields (those a schema inherits, e.g. the interaction switches) last,
    # where a dataclass puts them in its constructor
    for f in sorted(dataclasses.fields(cls), key=lambda f: bool(f.kw_only)):
        if not f.init:
            continue
        tp = hints[f.name]
        unit = f.metadata.get("unit", "")
        default = ""
        if f.default is not dataclasses.MISSING:
            default = f" (default {f.default!r})"
        lines.append(
            " " * indent
            + f"- `{f.name}`: {f.metadata.get('doc', '')}"
            + (f" [{unit}]" if unit else "")
            + f" — {type_name(tp) if not dataclasses.is_dataclass(tp) else 'mapping'}{default}"
        )
        nested = _nested_dataclass(tp)
        if nested is not None:
            lines.append(describe(nested, indent + 2))
    return "\n".join(lines)


def _nested_dataclass(tp: Any) -> type | None:
    if dataclasses.is_dataclass(tp):
        return tp
    for a in typing.get_args(tp):
        n = _nested_dataclass(a)
        if n is not None:
            return n
    return None
