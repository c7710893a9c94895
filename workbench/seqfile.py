"""MotionSequence → `*.seq.toml` text (tomlkit), an atomic save, and the pure edits the editor applies.

Saving edits the document the sequence came from where there is one: tomlkit keeps its comments,
its `name`/`description`, its layout and every value that did not change; segments and seeds that
moved keep their tables (and the comments in them). Every edit returns a new frozen MotionSequence
(dataclasses.replace); nothing here plans.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import replace
from pathlib import Path
from types import MappingProxyType

import numpy as np
import tomlkit
from tomlkit.exceptions import TOMLKitError
from tomlkit.items import AoT, Whitespace

from planner_core.errors import SpecError
from planner_core.files import atomic_write_text
from planner_core.frames import FOOT_OF
from planner_core.geometry import frozen_array
from planner_core.sequence import AUTO, MotionSequence, SeedSpec, Segment, sequence_from_table, sequence_to_table

#: the top-level keys a MotionSequence owns; any other key of the original (name, description) is kept
OWNED_KEYS = ("robot", "environment", "start", "segments", "seeds")
#: m (or unit-vector components): the loader re-normalises approach normals, which moves them by ~1e-16
READ_BACK_TOL = 1e-12


# ----------------------------------------------------------------------------------------------
# Writing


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


def _plain(item):
    """A tomlkit item (or plain value) as plain Python, for comparisons."""
    return item.unwrap() if hasattr(item, "unwrap") else item


def _number(value) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot write non-finite number {value} to a sequence file")
    return value


def _new_item(value):
    """A fresh tomlkit item in the packaged files' style: tables inline, numbers as floats."""
    if isinstance(value, dict):
        table = tomlkit.inline_table()
        for key, item in value.items():
            table[key] = _new_item(item)
        return table
    if isinstance(value, (list, tuple)):
        return [item if isinstance(item, str) else _number(item) for item in value]
    return value if isinstance(value, str) else _number(value)


def _merge(container, values: dict, owned=None) -> None:
    """Make `container` (a tomlkit table) hold `values`: unchanged items stay as written, dict-valued
    items are merged key by key, other keys in `owned` (all when None) are dropped."""
    for key in [k for k in container if (owned is None or k in owned) and k not in values]:
        del container[key]
    for key, value in values.items():
        if key in container and _plain(container[key]) == value:
            continue
        if isinstance(value, dict) and key in container and isinstance(_plain(container[key]), dict):
            _merge(container[key], value)
        else:
            container[key] = _new_item(value)


def _trimmed(table):
    """`table` without its trailing blank lines (the array of tables puts one between entries)."""
    body = table.value.body
    while body and body[-1][0] is None and isinstance(body[-1][1], Whitespace):
        body.pop()
    return table


def _pair_entries(old: list[dict], new: list[dict]) -> list[int | None]:
    """For each new entry, the index of the old table it continues (None: a new table): equal
    content first (moved or untouched entries keep their comments), then the rest in order."""
    pairs: list[int | None] = [None] * len(new)
    free = list(range(len(old)))
    for i, entry in enumerate(new):
        for j in ([i] if i in free else []) + free:
            if old[j] == entry:
                pairs[i] = j
                free.remove(j)
                break
    for i in range(len(new)):
        if pairs[i] is None and free:
            pairs[i] = free.pop(0)
    return pairs


def _merge_tables(document, name: str, entries: list[dict]) -> None:
    if not entries:
        document.pop(name, None)
        return
    existing = document.get(name)
    old_tables = list(existing.body) if isinstance(existing, AoT) else []
    array = tomlkit.aot()
    for entry, j in zip(entries, _pair_entries([_plain(t) for t in old_tables], entries)):
        table = _trimmed(old_tables[j]) if j is not None else tomlkit.table()
        _merge(table, entry)
        array.append(table)
    document[name] = array


def sequence_to_toml(sequence: MotionSequence, folder: Path | None = None, original: str | None = None) -> str:
    """The TOML text of `sequence` (planner_core.sequence.sequence_to_table), robot/environment
    paths relative to `folder` (the file's); `original` is the text of the document to edit."""
    table = sequence_to_table(sequence)
    table["robot"] = _reference(table["robot"], folder)
    table["environment"] = _reference(table["environment"], folder)
    document = tomlkit.document()
    if original is not None:
        try:
            document = tomlkit.parse(original)
        except TOMLKitError:
            pass            # not TOML any more: write a fresh document
    top = {key: table[key] for key in ("robot", "environment", "start") if key in table}
    _merge(document, top, owned=OWNED_KEYS[:3])
    for name in ("segments", "seeds"):
        _merge_tables(document, name, table.get(name, []))
    return tomlkit.dumps(document)


def save_sequence(sequence: MotionSequence, path: str | Path, original: str | Path | None = None) -> Path:
    """Write `sequence` to `path` atomically, editing the document at `original` (else the file at
    `path`, if any); the text is read back and compared with `sequence` (to READ_BACK_TOL) before it
    replaces the file."""
    path = Path(path).resolve()
    source = Path(original) if original is not None else path
    try:
        text = source.read_text(encoding="utf-8") if source.is_file() else None
    except (OSError, UnicodeDecodeError):
        text = None
    written = sequence_to_toml(sequence, path.parent, text)
    again = sequence_from_table(tomllib.loads(written), path)
    if not sequences_equal(sequence, again, tol=READ_BACK_TOL):
        raise SpecError(path, "<file>", "the written sequence does not read back equal (a writer bug; the file was not changed)")
    return atomic_write_text(path, written)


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
