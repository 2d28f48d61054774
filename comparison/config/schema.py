"""Typed, validated loading of YAML into frozen dataclasses.

YAML is read with the safe loader; every value remembers the line it came
from, so an error names ``file:line``, the dotted key and what is allowed.

A schema is a frozen dataclass whose fields carry metadata made by :func:`spec`:
a documentation string, a unit and an optional check (see :func:`positive`,
:func:`in_range`, ...). Supported field types: ``bool``, ``int``, ``float``,
``str``, ``Literal[...]``, ``X | None``, ``list[X]``, ``tuple[X, ...]``,
fixed-length ``tuple[X, Y, Z]``, ``dict[str, X]`` and nested schema
dataclasses. Unknown keys, missing keys and wrong types are errors; nothing is
filled in silently except a field's declared default.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from comparison.config.errors import InputError

Check = Callable[[Any], str | None]
#: A 3-vector in a schema (a YAML list of three numbers).
Vector = tuple[float, float, float]


class FrozenDict(dict):
    """A read-only, hashable dict: mapping fields of frozen schema objects."""

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items())))

    def _readonly(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("schema mappings are read-only; build a new object instead")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _readonly  # type: ignore[assignment]


class Located:
    """A loaded YAML document with the line of every key path."""

    def __init__(self, data: Any, lines: dict[tuple[Any, ...], int], file: str) -> None:
        self.data = data
        self.lines = lines
        self.file = file

    def line(self, path: tuple[Any, ...]) -> int | None:
        """Line of ``path`` or of its nearest ancestor."""
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), None)

    def error(self, path: tuple[Any, ...], message: str, fix: str | None = None) -> InputError:
        """An :class:`InputError` located at ``path``."""
        return InputError(
            message, file=self.file, key=dotted(path) or None, line=self.line(path), fix=fix
        )


def dotted(path: tuple[Any, ...]) -> str:
    """``('setups', 3, 'tolerance')`` -> ``'setups[3].tolerance'``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _construct(node: yaml.Node, path: tuple[Any, ...], lines: dict, file: str) -> Any:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise InputError("mapping keys must be plain scalars", file=file,
                                 line=key_node.start_mark.line + 1)
            if key_node.tag == "tag:yaml.org,2002:merge":
                raise InputError("YAML merge keys (<<) are not supported", file=file,
                                 line=key_node.start_mark.line + 1, fix="write the keys out")
            key = yaml.SafeLoader.construct_scalar(_LOADER, key_node)
            key = _resolve_scalar(key_node, key, file)
            if key in out:
                raise InputError(f"duplicate key {key!r}", file=file,
                                 key=dotted((*path, key)), line=key_node.start_mark.line + 1,
                                 fix="keep one of them")
            out[key] = _construct(value_node, (*path, key), lines, file)
            lines[(*path, key)] = key_node.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, (*path, i), lines, file) for i, v in enumerate(node.value)]
    value = yaml.SafeLoader.construct_scalar(_LOADER, node)
    return _resolve_scalar(node, value, file)


class _Loader(yaml.SafeLoader):
    pass


_LOADER = _Loader("")


def _resolve_scalar(node: yaml.ScalarNode, raw: str, file: str | None = None) -> Any:
    constructor = _LOADER.yaml_constructors.get(node.tag)
    if constructor is None:
        raise InputError(f"unsupported YAML tag {node.tag}", file=file,
                         line=node.start_mark.line + 1, fix="remove the tag: plain values only")
    value = constructor(_LOADER, node)
    # YAML 1.1 reads "1e-5" (no dot) as a string; accept it as a float.
    if isinstance(value, str) and node.style is None:
        try:
            f = float(value)
        except ValueError:
            return value
        if any(c in value for c in "eE") and math.isfinite(f):
            return f
    return value


def load_yaml(path: str | Path) -> Located:
    """Read a YAML file safely, recording the line of every key."""
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError("file not found", file=file, fix="check the path") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"cannot read file: {err}", file=file) from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(err, "problem", None) or str(err)
        raise InputError(f"not valid YAML: {problem}", file=file, line=line,
                         fix="fix the YAML syntax") from None
    if node is None:
        raise InputError("file is empty", file=file, fix="write the configuration")
    lines: dict[tuple[Any, ...], int] = {}
    data = _construct(node, (), lines, file)
    return Located(data, lines, file)


# ---------------------------------------------------------------- field specs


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


# ---------------------------------------------------------------- conversion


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
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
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


def describe(cls: type, indent: int = 0) -> str:
    """Markdown-ish reference of a schema: key, type, unit, doc, nested."""
    lines = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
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
