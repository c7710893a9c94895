"""MotionSequence → `*.seq.toml` text, an atomic save, and the pure edits the editor applies.

tomllib cannot write, and a sequence needs only a few TOML forms (strings, floats, arrays, inline
tables, arrays of tables), so this is a small writer rather than a new dependency. Every edit
returns a new frozen MotionSequence (dataclasses.replace); nothing here plans.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path
from types import MappingProxyType

import numpy as np

from planner_core.files import atomic_write_text
from planner_core.frames import FOOT_OF
from planner_core.geometry import frozen_array
from planner_core.sequence import AUTO, MotionSequence, SeedSpec, Segment, sequence_to_table


# ----------------------------------------------------------------------------------------------
# Writing


def _number(value: float) -> str:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot write non-finite number {value} to a sequence file")
    text = repr(value)  # shortest text that reads back to the same float
    return text if ("." in text or "e" in text or "inf" in text) else text + ".0"


def _vector(values) -> str:
    return "[" + ", ".join(_number(v) for v in np.asarray(values, dtype=float).reshape(-1)) + "]"


def _string(text: str) -> str:
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _reference(reference: str, folder: Path | None) -> str:
    """A packaged name stays a name; a path is written relative to the file's folder when possible."""
    if not (reference.endswith(".toml") or "/" in reference):
        return reference
    path = Path(reference)
    if folder is not None and path.is_absolute():
        try:
            return os.path.relpath(path, folder)
        except ValueError:
            return str(path)
    return str(path)


def _value(value) -> str:
    """A TOML value: string, number, array of numbers or strings, or an inline table."""
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{key} = {_value(item)}" for key, item in value.items()) + " }" if value else "{}"
    if isinstance(value, (list, tuple)):
        if value and isinstance(value[0], str):
            return "[" + ", ".join(_string(item) for item in value) + "]"
        return _vector(value)
    return _number(value)


def sequence_to_toml(sequence: MotionSequence, folder: Path | None = None) -> str:
    """The TOML text of `sequence` (planner_core.sequence.sequence_to_table, written out);
    robot/environment paths relative to `folder` (the file's)."""
    table = sequence_to_table(sequence)
    lines = [
        f"robot = {_string(_reference(table['robot'], folder))}",
        f"environment = {_string(_reference(table['environment'], folder))}",
    ]
    if "start" in table:
        lines += ["", "[start]"] + [f"{key} = {_value(item)}" for key, item in table["start"].items()]
    for name in ("segments", "seeds"):
        for entry in table.get(name, []):
            lines += ["", f"[[{name}]]"] + [f"{key} = {_value(item)}" for key, item in entry.items()]
    return "\n".join(lines) + "\n"


def save_sequence(sequence: MotionSequence, path: str | Path) -> Path:
    """Write `sequence` to `path` atomically; a failure leaves an existing file untouched."""
    path = Path(path).resolve()
    return atomic_write_text(path, sequence_to_toml(sequence, path.parent))


def sequences_equal(a: MotionSequence, b: MotionSequence, tol: float = 0.0) -> bool:
    """Same robot, environment, segments (durations, roles, targets, normals) and seeds."""
    if (a.robot, a.environment, len(a.segments), len(a.seeds)) != (b.robot, b.environment, len(b.segments), len(b.seeds)):
        return False
    start_a, start_b = getattr(a, "start", None), getattr(b, "start", None)
    if (start_a is None) != (start_b is None):
        return False
    if start_a is not None and (not np.allclose(start_a.xy, start_b.xy, rtol=0.0, atol=tol) or abs(start_a.yaw - start_b.yaw) > tol):
        return False
    for sa, sb in zip(a.segments, b.segments):
        if abs(sa.duration - sb.duration) > tol or set(sa.motion) != set(sb.motion) or sa.free != sb.free:
            return False
        if set(sa.normals) != set(sb.normals):
            return False
        for frame, value in sa.motion.items():
            other = sb.motion[frame]
            if isinstance(value, str) or isinstance(other, str):
                if not (isinstance(value, str) and isinstance(other, str) and value == other):
                    return False
            elif not np.allclose(value, other, rtol=0.0, atol=tol):
                return False
        for frame, value in sa.normals.items():
            if not np.allclose(value, sb.normals[frame], rtol=0.0, atol=tol):
                return False
    for ka, kb in zip(a.seeds, b.seeds):
        if ka.frames != kb.frames or not np.allclose(ka.point, kb.point, rtol=0.0, atol=tol):
            return False
    return True


# ----------------------------------------------------------------------------------------------
# Edits (pure: MotionSequence in, MotionSequence out)


def _segment(segment: Segment, motion=None, free=None, normals=None, duration=None) -> Segment:
    return replace(
        segment,
        duration=float(segment.duration if duration is None else duration),
        motion=MappingProxyType(dict(segment.motion if motion is None else motion)),
        free=frozenset(segment.free if free is None else free),
        normals=MappingProxyType(dict(segment.normals if normals is None else normals)),
    )


def _with_segment(sequence: MotionSequence, index: int, segment: Segment) -> MotionSequence:
    segments = list(sequence.segments)
    segments[index] = segment
    return replace(sequence, segments=tuple(segments))


def set_duration(sequence: MotionSequence, index: int, duration: float) -> MotionSequence:
    if not duration > 0:
        raise ValueError("a segment's duration must be positive")
    return _with_segment(sequence, index, _segment(sequence.segments[index], duration=duration))


def set_role(sequence: MotionSequence, index: int, frame: str, role: str, target=None) -> MotionSequence:
    """Make `frame` fixed, free, motion (to `target`, world m) or, for knees, "auto"."""
    segment = sequence.segments[index]
    motion, free, normals = dict(segment.motion), set(segment.free), dict(segment.normals)
    motion.pop(frame, None)
    free.discard(frame)
    if role == "free":
        free.add(frame)
    elif role == AUTO:
        if frame not in FOOT_OF:
            raise ValueError('"auto" is only for knees')
        motion[frame] = AUTO
    elif role == "motion":
        if target is None:
            raise ValueError("a motion frame needs a target")
        motion[frame] = frozen_array(target)
    elif role != "fixed":
        raise ValueError(f"unknown role {role!r}")
    if frame not in motion:
        normals.pop(frame, None)
    return _with_segment(sequence, index, _segment(segment, motion=motion, free=free, normals=normals))


def set_target(sequence: MotionSequence, index: int, frame: str, target) -> MotionSequence:
    segment = sequence.segments[index]
    motion = dict(segment.motion)
    motion[frame] = frozen_array(target)
    return _with_segment(sequence, index, _segment(segment, motion=motion))


def set_normal(sequence: MotionSequence, index: int, frame: str, normal) -> MotionSequence:
    """Approach normal of `frame` (normalised), or None to drop it."""
    segment = sequence.segments[index]
    normals = dict(segment.normals)
    if normal is None:
        normals.pop(frame, None)
    else:
        normal = np.asarray(normal, dtype=float)
        norm = float(np.linalg.norm(normal))
        if norm < 1e-9:
            raise ValueError("an approach normal must be non-zero")
        normals[frame] = frozen_array(normal / norm)
    return _with_segment(sequence, index, _segment(segment, normals=normals))


def add_segment(sequence: MotionSequence, index: int, duration: float = 2.0) -> MotionSequence:
    """Insert an all-fixed segment after `index` (at the end for index = -1 or len-1)."""
    new = Segment(duration=float(duration), motion=MappingProxyType({}), free=frozenset(), normals=MappingProxyType({}))
    segments = list(sequence.segments)
    position = len(segments) if index < 0 else index + 1
    segments.insert(position, new)
    return replace(sequence, segments=tuple(segments))


def duplicate_segment(sequence: MotionSequence, index: int) -> MotionSequence:
    segments = list(sequence.segments)
    segments.insert(index + 1, _segment(segments[index]))
    return replace(sequence, segments=tuple(segments))


def delete_segment(sequence: MotionSequence, index: int) -> MotionSequence:
    if len(sequence.segments) <= 1:
        raise ValueError("a sequence needs at least one segment")
    segments = list(sequence.segments)
    del segments[index]
    return replace(sequence, segments=tuple(segments))


def move_segment(sequence: MotionSequence, index: int, offset: int) -> MotionSequence:
    """Move segment `index` by `offset` places (clamped to the list)."""
    segments = list(sequence.segments)
    target = min(max(index + offset, 0), len(segments) - 1)
    segments.insert(target, segments.pop(index))
    return replace(sequence, segments=tuple(segments))


def add_seed(sequence: MotionSequence, point, frames=()) -> MotionSequence:
    seed = SeedSpec(point=frozen_array(point), frames=frozenset(frames))
    return replace(sequence, seeds=sequence.seeds + (seed,))


def move_seed(sequence: MotionSequence, index: int, point) -> MotionSequence:
    seeds = list(sequence.seeds)
    seeds[index] = replace(seeds[index], point=frozen_array(point))
    return replace(sequence, seeds=tuple(seeds))


def delete_seed(sequence: MotionSequence, index: int) -> MotionSequence:
    seeds = list(sequence.seeds)
    del seeds[index]
    return replace(sequence, seeds=tuple(seeds))


def set_robot_environment(sequence: MotionSequence, robot: str | None = None, environment: str | None = None) -> MotionSequence:
    return replace(sequence, robot=sequence.robot if robot is None else robot,
                   environment=sequence.environment if environment is None else environment)
