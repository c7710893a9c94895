"""The design's points and each point's inputs: its own environment and sequence files.

Every point gets a folder `points/<id>/` with `environment.toml` and `sequence.seq.toml`, the base
files with the point's values set, so that `mcplan plan points/<id>/sequence.seq.toml` re-plans it
alone and its plan file loads the scene it was planned in. Paths below `dynamic` are applied to the
robot's DynamicOptions by the worker (the robot is loaded there). Every point's files are parsed by
the same loaders as any input before the sweep starts: a bad value is a SpecError naming the sweep
file, the point and the field.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomlkit

from ..dynamic.options import DynamicOptions
from ..errors import SpecError
from ..files import atomic_write_text
from ..robot.model_files import resolve_profile
from ..scene import scene_from_table
from ..sequence import resolve_robot_reference, sequence_from_table
from ..spec import read_toml
from .paths import PathError, dataclass_set, table_set
from .spec import SweepSpec, environment_path

ENVIRONMENT_FILE = "environment.toml"
SEQUENCE_FILE = "sequence.seq.toml"


@dataclass(frozen=True)
class Point:
    """One point of the design: its position in it and its (parameter name, value) pairs."""

    index: int
    values: tuple[tuple[str, Any], ...]

    @property
    def id(self) -> str:
        return f"p{self.index:05d}"

    def describe(self) -> str:
        return ", ".join(f"{name} = {value:.6g}" if isinstance(value, float) else f"{name} = {value}"
                         for name, value in self.values)


@dataclass(frozen=True)
class PointInputs:
    """What a worker needs to plan a point (texts, not paths: a worker may run on another machine).
    `folder` is where the driver wrote the files; it names them in errors and in the plan."""

    point: Point
    folder: str
    environment_toml: str
    sequence_toml: str
    dynamic: tuple[tuple[tuple, Any], ...]   # (path below `dynamic`, value)

    @property
    def environment_path(self) -> Path:
        return Path(self.folder) / ENVIRONMENT_FILE

    @property
    def sequence_path(self) -> Path:
        return Path(self.folder) / SEQUENCE_FILE


def design_points(spec: SweepSpec) -> tuple[Point, ...]:
    """Every combination of the values (grid, the last parameter fastest), or `spec.points` draws
    from numpy's default generator seeded with `spec.seed` (random: uniform in [low, high) or one of
    the listed values)."""
    names = [p.name for p in spec.parameters]
    if spec.design == "grid":
        combos = itertools.product(*(p.values for p in spec.parameters))
        return tuple(Point(i, tuple(zip(names, combo))) for i, combo in enumerate(combos))
    rng = np.random.default_rng(spec.seed)
    points = []
    for i in range(spec.points):
        values = []
        for parameter in spec.parameters:
            if parameter.uniform is not None:
                values.append(float(rng.uniform(*parameter.uniform)))
            else:
                values.append(parameter.values[int(rng.integers(len(parameter.values)))])
        points.append(Point(i, tuple(zip(names, values))))
    return tuple(points)


def build_inputs(spec: SweepSpec, point: Point, out: Path, environments: dict) -> PointInputs:
    """The point's validated inputs (`environments` caches base environment tables by path)."""
    try:
        return _build(spec, point, out / "points" / point.id, environments)
    except (PathError, SpecError) as error:
        raise SpecError(spec.path, f"point {point.id} ({point.describe()})", str(error)) from None


def _build(spec: SweepSpec, point: Point, folder: Path, environments: dict) -> PointInputs:
    values = dict(point.values)
    sequence = copy.deepcopy(read_toml(spec.base))
    settings = [(target.tokens, target.value(values[p.name])) for p in spec.parameters for target in p.targets]
    for tokens, value in settings:
        if tokens[0] == "sequence":
            table_set(sequence, tokens[1:], value)
    source = environment_path(sequence, spec.base)
    if source not in environments:
        environments[source] = read_toml(source)
    environment = copy.deepcopy(environments[source])
    for tokens, value in settings:
        if tokens[0] == "environment":
            table_set(environment, tokens[1:], value)
    anchor_meshes(environment, source.parent)
    environment["description"] = f"{spec.path.name}, point {point.id}: {point.describe()}"
    sequence["environment"] = ENVIRONMENT_FILE
    sequence["robot"] = resolve_robot_reference(str(sequence["robot"]), spec.base.parent.resolve())
    resolve_profile(sequence["robot"])
    scene_from_table(environment, folder / ENVIRONMENT_FILE)
    sequence_from_table(sequence, folder / SEQUENCE_FILE)
    dynamic = tuple((tokens[1:], value) for tokens, value in settings if tokens[0] == "dynamic")
    apply_dynamic(DynamicOptions(), dynamic)
    return PointInputs(point, str(folder), tomlkit.dumps(environment), tomlkit.dumps(sequence), dynamic)


def anchor_meshes(environment: dict, base: Path) -> None:
    """Make relative mesh paths of obstacles absolute (the point's file lives elsewhere)."""
    for obstacle in environment.get("obstacles", []):
        if isinstance(obstacle, dict) and isinstance(obstacle.get("path"), str) and not Path(obstacle["path"]).is_absolute():
            obstacle["path"] = str((base / obstacle["path"]).resolve())


def apply_dynamic(options: DynamicOptions, settings) -> DynamicOptions:
    """`options` with each (path below `dynamic`, value) set (PathError or SpecError if bad)."""
    for tokens, value in settings:
        options = dataclass_set(options, tokens, value, ("dynamic",))
    return options


def write_inputs(inputs: PointInputs) -> None:
    Path(inputs.folder).mkdir(parents=True, exist_ok=True)
    atomic_write_text(inputs.environment_path, inputs.environment_toml)
    atomic_write_text(inputs.sequence_path, inputs.sequence_toml)
