"""`*.sweep.toml` → SweepSpec: the base sequence, the parameters, the design and the stages.

    base = "../sequences/g1_knee_knocker.seq.toml"   # relative to this file
    stages = ["kinematic", "dynamic"]                 # in order (see planner_core.sweep.stages)
    [design]
    kind = "grid"                                     # or "random", with points = N and seed = S
    [[parameters]]
    name = "sill_height"
    values = { start = 0.30, stop = 0.50, num = 10 }  # or a list, or { low = .., high = .. } (random)
    path = ["environment.obstacles.sill.size[2]",     # one path, or several set together, each
            { path = "environment.obstacles.sill.center[2]", scale = 0.5 }]  # to offset + scale × value

Every path is resolved against the base here, before anything runs (planner_core.sweep.points
then builds and validates every point's inputs).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SpecError
from ..scene import resolve_environment
from ..spec import Fields, read_toml
from ..dynamic.options import DynamicOptions
from .paths import PathError, check_kind, dataclass_get, dataclass_set, parse_path, table_get

ROOTS = ("environment", "sequence", "dynamic")
#: `robot` is short for `sequence.robot`.
ALIASES = {"robot": ("sequence", "robot")}
DESIGNS = ("grid", "random")
RESERVED = ("point", "index", "plan", "worker")


@dataclass(frozen=True)
class Target:
    """One path a parameter sets, to `offset + scale * value` (numbers) or to the value itself."""

    path: str
    tokens: tuple
    scale: float = 1.0
    offset: float = 0.0

    def value(self, x: Any) -> Any:
        if self.scale == 1.0 and self.offset == 0.0:
            return x
        return self.offset + self.scale * x


@dataclass(frozen=True)
class Parameter:
    """A swept quantity: its column `name`, the paths it sets, and its `values` (a tuple) or, in a
    random design only, the `uniform` interval (low, high) it is drawn from."""

    name: str
    targets: tuple[Target, ...]
    values: tuple | None
    uniform: tuple[float, float] | None


@dataclass(frozen=True)
class SweepSpec:
    path: Path
    base: Path
    stages: tuple[str, ...]
    design: str
    points: int | None      # random design: how many points
    seed: int | None        # random design: the generator's seed
    parameters: tuple[Parameter, ...]
    digest: str             # of the sweep file, the base sequence and its environment (resume guard)


def read_sweep(path: str | Path, known_stages: dict) -> SweepSpec:
    """Read and check a sweep file; `known_stages` maps stage names to their prerequisite stage."""
    path = Path(path)
    root = Fields(read_toml(path), path)
    root.reject_unknown({"name", "description", "base", "stages", "design", "parameters"})
    base = path.parent / root.string("base")
    base_table = read_toml(base)
    environment = environment_path(base_table, base)
    stages = tuple(root.string_list("stages", ["kinematic"]))
    check_stages(root, stages, known_stages)
    design = root.table_of("design", {})
    design.reject_unknown({"kind", "points", "seed"})
    kind = design.string("kind", "grid")
    if kind not in DESIGNS:
        raise design.error("kind", f"unknown design {kind!r} (expected one of: {', '.join(DESIGNS)})")
    random = kind == "random"
    if not random and (design.has("points") or design.has("seed")):
        raise design.error("points" if design.has("points") else "seed", "only a random design has points and a seed")
    points = design.integer("points", minimum=1) if random else None
    seed = design.integer("seed", minimum=0) if random else None
    bases = {"environment": read_toml(environment), "sequence": base_table}
    parameters = tuple(read_parameter(fields, bases, random) for fields in root.tables("parameters"))
    if not parameters:
        raise root.error("parameters", "a sweep needs at least one [[parameters]] table")
    names = [p.name for p in parameters]
    for i, name in enumerate(names):
        if name in names[:i] or name in RESERVED:
            raise SpecError(path, f"parameters[{i}].name", f"{name!r} is {'reserved' if name in RESERVED else 'used twice'}")
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in (path, base, environment))).hexdigest()[:16]
    return SweepSpec(path, base, stages, kind, points, seed, parameters, digest)


def environment_path(sequence_table: dict, sequence_path: Path) -> Path:
    """The environment file a sequence table names (a packaged name or a path relative to it)."""
    fields = Fields(sequence_table, sequence_path)
    return resolve_environment(fields.string("environment"), relative_to=sequence_path.parent)


def check_stages(root: Fields, stages: tuple[str, ...], known: dict) -> None:
    if not stages:
        raise root.error("stages", "name at least one stage")
    for i, stage in enumerate(stages):
        if stage not in known:
            raise root.error("stages", f"unknown stage {stage!r} (known: {', '.join(known)})")
        if stage in stages[:i]:
            raise root.error("stages", f"stage {stage!r} is listed twice")
        needs = known[stage]
        if needs is not None and needs not in stages[:i]:
            raise root.error("stages", f"stage {stage!r} needs {needs!r} before it")


def read_parameter(fields: Fields, bases: dict, random: bool) -> Parameter:
    fields.reject_unknown({"name", "path", "values"})
    raw = fields.raw("path")
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise fields.error("path", "name at least one path")
    targets = tuple(read_target(fields, item, i if isinstance(raw, list) else None, bases) for i, item in enumerate(items))
    values, uniform = read_values(fields, random)
    samples = values if values is not None else uniform
    for target in targets:
        numeric = target.scale != 1.0 or target.offset != 0.0
        for value in samples:
            if numeric and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise fields.error("values", f"{value!r}: a path with scale or offset needs numbers")
            try:
                if target.tokens[0] == "dynamic":
                    dataclass_set(DynamicOptions(), target.tokens[1:], target.value(value), ("dynamic",))
                else:
                    check_kind(table_get(bases[target.tokens[0]], target.tokens[1:]), target.value(value), target.path)
            except (PathError, SpecError) as error:
                raise fields.error("values", str(error)) from None
    return Parameter(fields.string("name", targets[0].path), targets, values, uniform)


def read_target(fields: Fields, item: Any, index: int | None, bases: dict) -> Target:
    key = "path" if index is None else f"path[{index}]"
    if isinstance(item, dict):
        table = Fields(item, fields.where, fields.name(key))
        table.reject_unknown({"path", "scale", "offset"})
        text, scale, offset = table.string("path"), table.number("scale", 1.0), table.number("offset", 0.0)
    elif isinstance(item, str):
        text, scale, offset = item, 1.0, 0.0
    else:
        raise fields.error(key, f"expected a dotted path or a table {{ path, scale, offset }}, got {item!r}")
    try:
        tokens = parse_path(text)
        tokens = ALIASES.get(tokens[0], (tokens[0],)) + tokens[1:]
        if tokens[0] not in ROOTS:
            raise PathError(f"{text!r} must start with one of: {', '.join(ROOTS + tuple(ALIASES))}")
        if len(tokens) < 2:
            raise PathError(f"{text!r} names no field")
        if tokens[0] == "dynamic":
            dataclass_get(DynamicOptions(), tokens[1:])
        else:
            table_get(bases[tokens[0]], tokens[1:])
    except PathError as error:
        raise fields.error(key, str(error)) from None
    return Target(text, tokens, scale, offset)


def read_values(fields: Fields, random: bool) -> tuple[tuple | None, tuple[float, float] | None]:
    """A list, a range {start, stop, num} (both ends included) or, in random designs, {low, high}."""
    raw = fields.raw("values")
    if isinstance(raw, list):
        if not raw:
            raise fields.error("values", "the list is empty")
        return tuple(raw), None
    table = fields.table_of("values")
    if table.has("low") or table.has("high"):
        table.reject_unknown({"low", "high"})
        if not random:
            raise fields.error("values", "{ low, high } draws values: only in a random design (use start, stop, num)")
        low, high = table.number("low"), table.number("high")
        if not high > low:
            raise table.error("high", f"must exceed low ({low})")
        return None, (low, high)
    table.reject_unknown({"start", "stop", "num"})
    start, stop, num = table.number("start"), table.number("stop"), table.integer("num", minimum=1)
    return tuple(float(v) for v in np.linspace(start, stop, num)), None
