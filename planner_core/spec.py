"""Typed field readers for the TOML input files: every failure is a SpecError naming file and field.

Used by the scene, robot-profile and sequence loaders so that a bad file never surfaces as a
traceback from numpy or scipy.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .errors import SpecError

_MISSING = object()


def read_toml(path: Path) -> dict:
    """Parse a TOML file; syntax errors and missing files become SpecError."""
    try:
        with open(path, "rb") as stream:
            return tomllib.load(stream)
    except FileNotFoundError:
        raise SpecError(path, "<file>", "file not found") from None
    except tomllib.TOMLDecodeError as error:
        raise SpecError(path, "<file>", f"not valid TOML: {error}") from None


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

    def string(self, key: str, default: Any = _MISSING) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {value!r}")
        return value

    def number(self, key: str, default: Any = _MISSING, positive: bool = False) -> float:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"must be positive, got {value}")
        return float(value)

    def integer(self, key: str, default: Any = _MISSING, minimum: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be at least {minimum}, got {value}")
        return value

    def vector(self, key: str, length: int, default: Any = _MISSING) -> np.ndarray:
        value = self.raw(key, default)
        return as_vector(value, length, self.where, self.name(key))

    def matrix(self, key: str, columns: int) -> np.ndarray:
        value = self.raw(key)
        if not isinstance(value, list) or not value:
            raise self.error(key, f"expected a non-empty list of {columns}-vectors")
        rows = [as_vector(row, columns, self.where, f"{self.name(key)}[{i}]") for i, row in enumerate(value)]
        return np.array(rows)

    def table_of(self, key: str, default: Any = _MISSING) -> "Fields":
        value = self.raw(key, default)
        return Fields(value, self.where, self.name(key))

    def tables(self, key: str) -> list["Fields"]:
        """An array of tables (`[[key]]`), possibly empty."""
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise self.error(key, "expected an array of tables ([[...]])")
        return [Fields(item, self.where, f"{self.name(key)}[{i}]") for i, item in enumerate(value)]

    def string_list(self, key: str, default: Any = _MISSING) -> list[str]:
        value = self.raw(key, default)
        if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
            raise self.error(key, f"expected a list of strings, got {value!r}")
        return list(value)

    def reject_unknown(self, allowed: set[str]) -> None:
        """Unknown keys are almost always typos: name them instead of ignoring them."""
        for key in self.table:
            if key not in allowed:
                raise self.error(key, f"unknown field (expected one of: {', '.join(sorted(allowed))})")


def as_vector(value: Any, length: int, where: Path | str, field: str) -> np.ndarray:
    """A finite float vector of exactly `length` entries, or a SpecError."""
    if not isinstance(value, (list, tuple)):
        raise SpecError(where, field, f"expected a list of {length} numbers, got {value!r}")
    if len(value) != length:
        raise SpecError(where, field, f"expected {length} numbers, got {len(value)}")
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise SpecError(where, field, f"expected finite numbers, got {item!r}")
    return np.array(value, dtype=float)
