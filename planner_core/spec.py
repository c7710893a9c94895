"""Typed field readers for the TOML input files: every failure is a SpecError naming file and field.

Used by the scene, robot-profile and sequence loaders so that a bad file never surfaces as a
traceback from numpy or scipy. The limits below bound what a file can make the planner do (memory,
run time); docs/formats.md lists them per field.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .errors import SpecError

_MISSING = object()

#: Largest input file read (bytes): every packaged file is under 10 kB.
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of tables and arrays in an input file (the formats need 4).
MAX_DEPTH = 16
#: Largest magnitude of any number in a vector field (positions m, angles rad, normals, scales).
MAX_COORDINATE = 1e3
#: Longest value shown in an error message (characters).
SHOWN_CHARS = 80


def shown(value: Any) -> str:
    """repr(value), cut to SHOWN_CHARS: an error never echoes a huge value."""
    text = repr(value)
    return text if len(text) <= SHOWN_CHARS else f"{text[:SHOWN_CHARS - 20]}…({len(text)} characters)"


def read_bytes(path: Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of a regular file of at most `limit` bytes; anything else is a SpecError."""
    try:
        if not Path(path).is_file():
            problem = "file not found" if not Path(path).exists() else "not a regular file"
            raise SpecError(path, "<file>", problem)
        with open(path, "rb") as stream:
            data = stream.read(limit + 1)
    except OSError as error:
        raise SpecError(path, "<file>", f"cannot read: {error.strerror or error}") from None
    except ValueError as error:   # an embedded NUL in the name
        raise SpecError(path, "<file>", f"invalid file name: {error}") from None
    if len(data) > limit:
        raise SpecError(path, "<file>", f"larger than {limit} bytes")
    return data


def read_text(path: Path, limit: int = MAX_FILE_BYTES) -> str:
    """A regular UTF-8 text file of at most `limit` bytes, or a SpecError."""
    data = read_bytes(path, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise SpecError(path, "<file>", f"not UTF-8 text (byte {error.start}: {data[error.start:error.start + 1]!r})") from None


def read_toml(path: Path) -> dict:
    """Parse a TOML file; unreadable, oversized, binary, malformed or too deeply nested files
    become SpecError."""
    text = read_text(path)
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise SpecError(path, "<file>", f"not valid TOML: {error}") from None
    except RecursionError:
        raise SpecError(path, "<file>", f"nested deeper than {MAX_DEPTH} levels") from None
    except ValueError as error:   # an integer of more than 4,300 digits
        raise SpecError(path, "<file>", f"not a usable TOML number: {error}") from None
    check_depth(table, path)
    return table


def check_depth(value: Any, where: Path | str, limit: int = MAX_DEPTH) -> None:
    """A SpecError when tables and arrays nest deeper than `limit` (iterative: no recursion)."""
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if depth > limit:
            raise SpecError(where, "<file>", f"nested deeper than {limit} levels")
        if isinstance(item, dict):
            stack.extend((child, depth + 1) for child in item.values())
        elif isinstance(item, list):
            stack.extend((child, depth + 1) for child in item)


class Fields:
    """One TOML table with the path used in error messages (`where` file, `prefix` dotted field)."""

    def __init__(self, table: Any, where: Path | str, prefix: str = ""):
        self.where = where
        self.prefix = prefix
        if not isinstance(table, dict):
            raise SpecError(where, prefix or "<root>", f"expected a table, got {type(table).__name__}")
        self.table = table

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, problem: str) -> SpecError:
        return SpecError(self.where, self.name(key), problem)

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.table:
            if default is _MISSING:
                raise self.error(key, "missing field")
            return default
        return self.table[key]

    def string(self, key: str, default: Any = _MISSING, max_length: int = 1000) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {shown(value)}")
        if len(value) > max_length:
            raise self.error(key, f"longer than {max_length} characters")
        return value

    def number(self, key: str, default: Any = _MISSING, positive: bool = False,
               within: tuple[float, float] | None = None) -> float:
        """A finite number; `positive`: > 0; `within` (low, high): low <= value <= high."""
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"expected a finite number, got {shown(value)}")
        if positive and value <= 0:
            raise self.error(key, f"must be positive, got {value}")
        if within is not None and not within[0] <= value <= within[1]:
            raise self.error(key, f"must be between {within[0]:g} and {within[1]:g}, got {value:g}")
        return float(value)

    def integer(self, key: str, default: Any = _MISSING, minimum: int | None = None,
                maximum: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {shown(value)}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be at most {maximum}, got {value}")
        return value

    def vector(self, key: str, length: int, default: Any = _MISSING) -> np.ndarray:
        value = self.raw(key, default)
        return as_vector(value, length, self.where, self.name(key))

    def matrix(self, key: str, columns: int, max_rows: int = 10_000) -> np.ndarray:
        value = self.raw(key)
        if not isinstance(value, list) or not value:
            raise self.error(key, f"expected a non-empty list of {columns}-vectors")
        if len(value) > max_rows:
            raise self.error(key, f"more than {max_rows} rows ({len(value)})")
        rows = [as_vector(row, columns, self.where, f"{self.name(key)}[{i}]") for i, row in enumerate(value)]
        return np.array(rows)

    def table_of(self, key: str, default: Any = _MISSING) -> "Fields":
        value = self.raw(key, default)
        return Fields(value, self.where, self.name(key))

    def tables(self, key: str, max_count: int = 1000) -> list["Fields"]:
        """An array of at most `max_count` tables (`[[key]]`), possibly empty."""
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise self.error(key, "expected an array of tables ([[...]])")
        if len(value) > max_count:
            raise self.error(key, f"more than {max_count} tables ({len(value)})")
        return [Fields(item, self.where, f"{self.name(key)}[{i}]") for i, item in enumerate(value)]

    def string_list(self, key: str, default: Any = _MISSING) -> list[str]:
        value = self.raw(key, default)
        if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
            raise self.error(key, f"expected a list of strings, got {shown(value)}")
        return list(value)

    def reject_unknown(self, allowed: set[str]) -> None:
        """Unknown keys are almost always typos: name them instead of ignoring them."""
        for key in self.table:
            if key not in allowed:
                raise self.error(key, f"unknown field (expected one of: {', '.join(sorted(allowed))})")


def as_vector(value: Any, length: int, where: Path | str, field: str, limit: float = MAX_COORDINATE) -> np.ndarray:
    """A finite float vector of exactly `length` entries, each within ±`limit`, or a SpecError."""
    if not isinstance(value, (list, tuple)):
        raise SpecError(where, field, f"expected a list of {length} numbers, got {shown(value)}")
    if len(value) != length:
        raise SpecError(where, field, f"expected {length} numbers, got {len(value)}")
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise SpecError(where, field, f"expected finite numbers, got {shown(item)}")
        if abs(item) > limit:
            raise SpecError(where, field, f"{item:g} is beyond ±{limit:g}")
    return np.array(value, dtype=float)
