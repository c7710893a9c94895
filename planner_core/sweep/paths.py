"""Dotted parameter paths: parsing, and setting them in TOML tables and in frozen dataclasses.

    environment.obstacles.sill.size[2]     a key of a table, a list item by its `name`, an index
    sequence.segments[1].duration
    dynamic.contacts.default_friction      a field of DynamicOptions, through its groups

A key into a list of tables selects the item whose `name` is that key. Paths into tables (the
environment and sequence files) must exist in the base file; paths into dataclasses must name a field
(or a key of a Mapping field, which may be new). A value must be of the kind already there (a number
for a number, a string for a string, a list for a list). Errors are `PathError`s, which the caller
turns into a SpecError naming its own file and field.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_\-]*)((?:\[\d+\])*)$")


class PathError(ValueError):
    """A path that does not resolve, or a value of the wrong kind for it."""


def parse_path(text: str) -> tuple[str | int, ...]:
    """`a.b[2].c` → ("a", "b", 2, "c"); keys are str, indices int."""
    if not isinstance(text, str) or not text:
        raise PathError(f"expected a dotted path, got {text!r}")
    tokens: list[str | int] = []
    for part in text.split("."):
        match = _TOKEN.match(part)
        if match is None:
            raise PathError(f"{text!r}: {part!r} is not a key optionally followed by [index]")
        tokens.append(match.group(1))
        tokens.extend(int(i) for i in re.findall(r"\[(\d+)\]", match.group(2)))
    return tuple(tokens)


def format_path(tokens) -> str:
    text = ""
    for token in tokens:
        text += f"[{token}]" if isinstance(token, int) else (f".{token}" if text else token)
    return text


def _child(container: Any, token: str | int, where: str) -> Any:
    """The item `token` of a table or list (a str token into a list selects by `name`)."""
    if isinstance(token, int):
        if not isinstance(container, list):
            raise PathError(f"{where} is not a list, cannot take [{token}]")
        if token >= len(container):
            raise PathError(f"{where}[{token}]: index out of range ({where} has {len(container)} items)")
        return token
    if isinstance(container, dict):
        if token not in container:
            raise PathError(f"{where}: no field {token!r} (fields: {', '.join(sorted(container)) or 'none'})")
        return token
    if isinstance(container, list):
        names = [item.get("name") for item in container if isinstance(item, dict)]
        if token in names:
            return names.index(token)
        raise PathError(f"{where}: no item named {token!r} (names: {', '.join(str(n) for n in names if n) or 'none'})")
    raise PathError(f"{where} is a value ({container!r}), it has no field {token!r}")


def check_kind(current: Any, value: Any, where: str) -> Any:
    """`value` converted to the kind of `current` (the value it replaces), or PathError."""
    def kind(x):
        if isinstance(x, bool):
            return "a boolean"
        if isinstance(x, (int, float)):
            return "a number"
        if isinstance(x, str):
            return "a string"
        if isinstance(x, (list, tuple)):
            return "a list"
        return "a table" if isinstance(x, (dict, Mapping)) or dataclasses.is_dataclass(x) else type(x).__name__
    if current is None:
        return value
    if kind(current) == "a table":
        raise PathError(f"{where} is a table: give the path of one of its fields")
    if kind(value) != kind(current):
        raise PathError(f"{where} holds {kind(current)}, got {value!r}")
    if isinstance(current, int) and not isinstance(current, bool) and isinstance(value, float):
        if not value.is_integer():
            raise PathError(f"{where} holds an integer, got {value!r}")
        return int(value)
    if isinstance(current, float) and not isinstance(value, bool) and isinstance(value, int):
        return float(value)
    return value


def table_get(table: dict, tokens) -> Any:
    """The value at `tokens` (which must exist) in a nested TOML table."""
    node = table
    for depth, token in enumerate(tokens):
        node = node[_child(node, token, format_path(tokens[:depth]) or "<root>")]
    return node


def table_set(table: dict, tokens, value: Any) -> None:
    """Set the existing value at `tokens` in a nested TOML table, in place (kind checked)."""
    parent = table_get(table, tokens[:-1])
    key = _child(parent, tokens[-1], format_path(tokens[:-1]) or "<root>")
    parent[key] = check_kind(parent[key], value, format_path(tokens))


def dataclass_set(obj: Any, tokens, value: Any, done: tuple = ()) -> Any:
    """A copy of the frozen dataclass `obj` with the field at `tokens` replaced by `value`: fields of
    nested dataclasses by name, keys of Mapping fields (new keys allowed), items of tuples by index.
    `done` is the path walked so far (for messages)."""
    if not tokens:
        return check_kind(obj, value, format_path(done))
    token, rest = tokens[0], tokens[1:]
    where, here = format_path(done) or type(obj).__name__, (*done, token)
    if dataclasses.is_dataclass(obj) and isinstance(token, str):
        names = [f.name for f in dataclasses.fields(obj)]
        if token not in names:
            raise PathError(f"{where}: no field {token!r} (fields: {', '.join(names)})")
        return dataclasses.replace(obj, **{token: dataclass_set(getattr(obj, token), rest, value, here)})
    if isinstance(obj, Mapping) and isinstance(token, str):
        current = obj.get(token)
        if current is None and rest:
            raise PathError(f"{format_path(here)}: no such key")
        return MappingProxyType({**obj, token: dataclass_set(current, rest, value, here)})
    if isinstance(obj, tuple) and isinstance(token, int):
        if token >= len(obj):
            raise PathError(f"{format_path(here)}: index out of range ({where} has {len(obj)} items)")
        return obj[:token] + (dataclass_set(obj[token], rest, value, here),) + obj[token + 1:]
    what = "index" if isinstance(token, int) else "field"
    raise PathError(f"{where} ({type(obj).__name__}) has no {what} {token!r}")


def dataclass_get(obj: Any, tokens) -> Any:
    """The value at `tokens` in a tree of dataclasses, Mappings and tuples (None for a Mapping key
    not there yet, which dataclass_set may add)."""
    for depth, token in enumerate(tokens):
        where = format_path(tokens[:depth]) or type(obj).__name__
        if dataclasses.is_dataclass(obj) and isinstance(token, str):
            names = [f.name for f in dataclasses.fields(obj)]
            if token not in names:
                nested = find_field(obj, token)
                hint = f"; it is {format_path(tokens[:depth] + nested)}" if nested else ""
                raise PathError(f"{where}: no field {token!r} (fields: {', '.join(names)}{hint})")
            obj = getattr(obj, token)
        elif isinstance(obj, Mapping) and isinstance(token, str):
            if token not in obj and depth + 1 < len(tokens):
                raise PathError(f"{format_path(tokens[:depth + 1])}: no such key")
            obj = obj.get(token)
        elif isinstance(obj, tuple) and isinstance(token, int) and token < len(obj):
            obj = obj[token]
        else:
            raise PathError(f"{where} ({type(obj).__name__}) has no {'index' if isinstance(token, int) else 'field'} {token!r}")
    return obj


def find_field(obj: Any, name: str, prefix: tuple = ()) -> tuple | None:
    """The path of the first field called `name` in a tree of dataclasses (depth first), else None:
    lets the sweep set, e.g., the solver's thread count without knowing how the options are grouped."""
    if not dataclasses.is_dataclass(obj):
        return None
    for item in dataclasses.fields(obj):
        if item.name == name:
            return (*prefix, name)
    for item in dataclasses.fields(obj):
        found = find_field(getattr(obj, item.name), name, (*prefix, item.name))
        if found is not None:
            return found
    return None
