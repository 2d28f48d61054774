"""YAML read safely, every value with the line it came from.

:func:`load_yaml` composes a file with the safe loader and records the line of every
key path, so an error made later (:mod:`comparison.config.schema`) can name
``file:line``, the dotted key (:func:`dotted`) and what is allowed. Merge keys, tags and
non-scalar keys are refused; ``1e-5`` (no dot) reads as a number.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import yaml

from comparison.config.errors import InputError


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

