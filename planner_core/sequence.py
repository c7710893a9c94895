"""Motion sequence TOML (`*.seq.toml`) → MotionSequence, and its meaning in planned frame positions.

A sequence is a list of segments; in each, every planned frame is *fixed* (does not move), *motion*
(reaches a target at the segment's end) or *free* (left to the optimiser). Targets are world
positions (m); foot targets are *sole* points on a contact surface, turned into ankle-frame targets
by the robot's ankle height along that surface's normal; `"auto"` knee targets follow their foot. A
hand target near a surface (within the hand's clearance + HAND_HOLD_TOL) holds it: for a robot with a
contact patch on that hand, the target is projected onto the surface's face (planner_core.surfaces) and
the hand frame planned at the patch's depth above it, so that the patch touches the surface.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from .errors import SpecError
from .frames import FEET, FOOT_OF, FRAMES, HANDS
from .geometry import frozen_array
from .scene import MAX_SEEDS, Scene, Start, Surface, check_seed, read_start, resolve_environment
from .spec import Fields, as_vector, read_toml
from .surfaces import beside_face, project_onto_face, surface_face

AUTO = "auto"
#: A foot target must lie this close (m) to a contact surface.
FOOT_ON_SURFACE_TOL = 0.02
#: A fixed hand whose position is within its clearance plus this (m) of a surface holds it, if it is
#: also within this of the surface's face (in the plane: a target beside the jamb does not hold it).
HAND_HOLD_TOL = 0.03
#: Segment durations (s), the number of segments and the whole sequence's duration (s) a file may ask
#: for: the checks sample every curve at 1 kHz, the dynamic stage puts a knot every few centiseconds.
SEGMENT_DURATION_S = (0.1, 300.0)
MAX_SEGMENTS = 100
MAX_SEQUENCE_S = 600.0


@dataclass(frozen=True, eq=False)
class Segment:
    """One segment: `duration` (s), `motion` targets (world m, or "auto" for knees), `free` frames,
    optional approach `normals` (unit) of new contacts."""

    duration: float
    motion: Mapping[str, np.ndarray | str]
    free: frozenset[str]
    normals: Mapping[str, np.ndarray]

    def role(self, frame: str) -> str:
        """'motion', 'free' or 'fixed'."""
        if frame in self.motion:
            return "motion"
        return "free" if frame in self.free else "fixed"


@dataclass(frozen=True, eq=False)
class SeedSpec:
    """An extra IRIS seed (world m), for the listed frames or (empty) for every frame."""

    point: np.ndarray
    frames: frozenset[str]


@dataclass(frozen=True, eq=False)
class MotionSequence:
    robot: str
    environment: str
    segments: tuple[Segment, ...]
    seeds: tuple[SeedSpec, ...]
    path: Path | None = None
    #: Where the robot stands at t = 0 when the sequence overrides the environment's [start].
    start: Start | None = None

    def start_in(self, scene: Scene) -> Start:
        """The robot's start: the sequence's own, else the environment's."""
        return self.start if self.start is not None else scene.start

    @property
    def times(self) -> np.ndarray:
        """Segment boundary times (s): 0, t_1, …, t_S."""
        return np.concatenate([[0.0], np.cumsum([s.duration for s in self.segments])])


def resolve_robot_reference(reference: str, relative_to: Path | None) -> str:
    """A packaged robot name stays a name; a path is made relative to the sequence file."""
    if reference.endswith(".toml") or "/" in reference:
        path = Path(reference)
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
        return str(path)
    return reference


def parse_sequence(path: Path) -> MotionSequence:
    """Read and check the file's own structure (no scene or robot needed)."""
    path = Path(path)
    return sequence_from_table(read_toml(path), path)


def sequence_from_table(table: dict, path: Path) -> MotionSequence:
    """A MotionSequence from the TOML table of a `*.seq.toml` (or its JSON copy in a plan);
    `path` names the source in errors and anchors relative robot/environment paths."""
    path = Path(path)
    root = Fields(table, path)
    root.reject_unknown({"robot", "environment", "segments", "seeds", "start", "name", "description"})
    root.string("name", "", max_length=100)
    root.string("description", "")
    segments = tuple(read_segment(fields) for fields in root.tables("segments", MAX_SEGMENTS))
    if not segments:
        raise root.error("segments", "a sequence needs at least one [[segments]] table")
    total = sum(segment.duration for segment in segments)
    if total > MAX_SEQUENCE_S:
        raise root.error("segments", f"last {total:g} s in all, more than {MAX_SEQUENCE_S:g} s")
    seeds = []
    for fields in root.tables("seeds", MAX_SEEDS):
        fields.reject_unknown({"point", "frames"})
        frames = fields.string_list("frames", [])
        for frame in frames:
            check_frame_name(fields, "frames", frame)
        seeds.append(SeedSpec(point=frozen_array(fields.vector("point", 3)), frames=frozenset(frames)))
    environment = root.string("environment")
    return MotionSequence(
        robot=resolve_robot_reference(root.string("robot"), path.parent),
        environment=str(resolve_environment(environment, path.parent)) if ("/" in environment or environment.endswith(".toml")) else environment,
        segments=segments,
        seeds=tuple(seeds),
        path=path,
        start=read_start(root.table_of("start")) if root.has("start") else None,
    )


def is_auto(value) -> bool:
    return isinstance(value, str) and value == AUTO


def check_frame_name(fields: Fields, key: str, frame: str) -> None:
    if frame not in FRAMES:
        raise fields.error(key, f"unknown frame {frame!r} (planned frames: {', '.join(FRAMES)})")


def read_segment(fields: Fields) -> Segment:
    fields.reject_unknown({"duration", "motion", "free", "normals"})
    duration = fields.number("duration", within=SEGMENT_DURATION_S)
    motion_table = fields.table_of("motion", {})
    motion: dict[str, np.ndarray | str] = {}
    for frame, value in motion_table.table.items():
        check_frame_name(motion_table, frame, frame)
        if value == AUTO:
            if frame not in FOOT_OF:
                raise motion_table.error(frame, '"auto" targets are only for knees (LK, RK)')
            motion[frame] = AUTO
        else:
            motion[frame] = frozen_array(as_vector(value, 3, fields.where, motion_table.name(frame)))
    free = fields.string_list("free", [])
    for frame in free:
        check_frame_name(fields, "free", frame)
        if frame in motion:
            raise fields.error("free", f"frame {frame} is both in motion and free")
    for knee, foot in FOOT_OF.items():
        if is_auto(motion.get(knee)) and foot not in motion:
            raise motion_table.error(knee, f'"auto" needs a target for {foot} in the same segment')
    normals_table = fields.table_of("normals", {})
    normals = {}
    for frame, value in normals_table.table.items():
        check_frame_name(normals_table, frame, frame)
        if frame not in motion:
            raise normals_table.error(frame, f"an approach normal needs {frame} in motion in this segment")
        normal = as_vector(value, 3, fields.where, normals_table.name(frame))
        if np.linalg.norm(normal) < 1e-9:
            raise normals_table.error(frame, "must be a non-zero vector")
        normals[frame] = frozen_array(normal / np.linalg.norm(normal))
    return Segment(duration=duration, motion=MappingProxyType(motion), free=frozenset(free), normals=MappingProxyType(normals))


def sequence_to_table(sequence: MotionSequence) -> dict:
    """The TOML/JSON table of a sequence (inverse of sequence_from_table for packaged names)."""
    table: dict = {"robot": sequence.robot, "environment": sequence.environment}
    if sequence.start is not None:
        table["start"] = {"xy": sequence.start.xy.tolist(), "yaw": float(sequence.start.yaw)}
    table["segments"] = []
    for segment in sequence.segments:
        entry: dict = {"duration": float(segment.duration)}
        entry["motion"] = {f: (v if isinstance(v, str) else np.asarray(v).tolist()) for f, v in segment.motion.items()}
        if segment.free:
            entry["free"] = sorted(segment.free, key=FRAMES.index)
        if segment.normals:
            entry["normals"] = {f: np.asarray(v).tolist() for f, v in segment.normals.items()}
        table["segments"].append(entry)
    if sequence.seeds:
        table["seeds"] = [
            {"point": seed.point.tolist(), **({"frames": sorted(seed.frames, key=FRAMES.index)} if seed.frames else {})}
            for seed in sequence.seeds
        ]
    return table


def nearest_surface(scene: Scene, point: np.ndarray) -> tuple[Surface | None, float]:
    """The surface plane closest to `point` and the unsigned distance (m) to it."""
    best, distance = None, np.inf
    for surface in scene.surfaces:
        d = abs(float(surface.distance(point)))
        if d < distance:
            best, distance = surface, d
    return best, distance


@dataclass(frozen=True, eq=False)
class PlannedSequence:
    """A sequence in planned-frame terms: start positions, per-segment targets and contacts.

    `targets[j][f]` is frame f's world target (m) at the end of segment j (motion frames only; feet
    already offset to the ankle). `contacts[j][f]` is the surface frame f touches while fixed in
    segment j. `start[f]` are the standing frame positions at the scene's start. `hand_contacts[j][h]`
    says where hand h's target of segment j was projected to hold its surface (HandContact; hands of a
    robot with contact patches only).
    """

    sequence: MotionSequence
    start: Mapping[str, np.ndarray]
    targets: tuple[Mapping[str, np.ndarray], ...]
    contacts: tuple[Mapping[str, Surface], ...]
    approach: tuple[Mapping[str, np.ndarray], ...]
    hand_contacts: tuple[Mapping[str, "HandContact"], ...] = ()


@dataclass(frozen=True, eq=False)
class HandContact:
    """A hand target that holds a surface: `written`, the sequence's target (world m), and `point`, where
    the hand's contact patch touches: `written` projected onto the surface's face, the patch's
    edge_margin inside its edges (planner_core.surfaces). The planned hand frame's target is `point` + patch depth × normal."""

    written: np.ndarray
    point: np.ndarray


def plan_targets(sequence: MotionSequence, scene: Scene, robot) -> PlannedSequence:
    """Resolve targets (sole → ankle, auto knees), contacts and approach normals; validate them."""
    where = sequence.path or "sequence"
    start = robot.standing_frame_positions(sequence.start_in(scene))
    check_start_pose(sequence, scene, start)
    standing_knee_offset = {knee: start[knee] - start[foot] for knee, foot in FOOT_OF.items()}
    position = dict(start)
    surface_of: dict[str, Surface | None] = {f: (scene_ground(scene, start[f], robot, f) if f in FEET else None) for f in FRAMES}
    targets, contacts, approach, projected = [], [], [], []
    for j, segment in enumerate(sequence.segments):
        field = f"segments[{j}].motion"
        segment_targets: dict[str, np.ndarray] = {}
        segment_approach: dict[str, np.ndarray] = {}
        segment_projected: dict[str, HandContact] = {}
        for frame in FRAMES:
            value = segment.motion.get(frame)
            if value is None or isinstance(value, str):
                continue
            target = np.array(value, dtype=float)
            if frame in FEET:
                surface, distance = nearest_surface(scene, target)
                if surface is None or distance > FOOT_ON_SURFACE_TOL:
                    name = surface.name if surface else "none"
                    raise SpecError(where, f"{field}.{frame}", f"foot target {target.tolist()} is not on a contact surface (nearest: {name}, {100 * distance:.1f} cm away)")
                target = target - surface.distance(target) * surface.normal + robot.ankle_height[frame] * surface.normal
                surface_of[frame] = surface
            elif frame in HANDS:
                surface, distance = nearest_surface(scene, target)
                face = surface_face(scene, surface) if surface is not None else None
                holds = (surface is not None and distance <= robot.clearance[frame] + HAND_HOLD_TOL
                         and beside_face(target, surface, face) <= HAND_HOLD_TOL)
                surface_of[frame] = surface if holds else None
                patch = robot.hand_patches.get(frame)
                if holds and patch is not None:   # the patch onto the surface, the frame behind it
                    point = project_onto_face(target, surface, face, patch.edge_margin)
                    segment_projected[frame] = HandContact(frozen_array(target), frozen_array(point))
                    target = point + patch.depth * np.asarray(surface.normal)
            segment_targets[frame] = target
        for knee, foot in FOOT_OF.items():
            if is_auto(segment.motion.get(knee)):
                segment_targets[knee] = segment_targets[foot] + standing_knee_offset[knee]
        for frame, target in segment_targets.items():
            check_target(scene, robot, target, where, f"{field}.{frame}", frame)
            position[frame] = target
            normal = segment.normals.get(frame)
            if normal is None and surface_of.get(frame) is not None:
                normal = surface_of[frame].normal
            if normal is not None:
                segment_approach[frame] = np.asarray(normal)
        segment_contacts = {
            f: surface_of[f] for f in FEET + HANDS if segment.role(f) == "fixed" and surface_of.get(f) is not None
        }
        for f in FRAMES:
            if segment.role(f) == "free" and f in surface_of:
                surface_of[f] = None
        targets.append(MappingProxyType(segment_targets))
        contacts.append(MappingProxyType(segment_contacts))
        approach.append(MappingProxyType(segment_approach))
        projected.append(MappingProxyType(segment_projected))
    return PlannedSequence(
        sequence=sequence, start=MappingProxyType(start), targets=tuple(targets),
        contacts=tuple(contacts), approach=tuple(approach), hand_contacts=tuple(projected),
    )


def check_start_pose(sequence: MotionSequence, scene: Scene, start: Mapping[str, np.ndarray]) -> None:
    """Every planned frame of the standing pose must lie inside the IRIS domain (a SpecError naming
    the `start` that puts it outside: the sequence's, else the environment's)."""
    where = (sequence.path or "sequence") if sequence.start is not None else (scene.path or scene.name)
    lower, upper = scene.domain_bounds
    for frame in FRAMES:
        if not scene.domain.contains(start[frame]):
            raise SpecError(where, "start.xy", f"the standing {frame} at {np.round(start[frame], 3).tolist()} is outside "
                                              f"the domain {lower.tolist()}..{upper.tolist()}")


def scene_ground(scene: Scene, ankle: np.ndarray, robot, foot: str) -> Surface | None:
    """The surface a standing foot rests on (its sole point within tolerance of the plane)."""
    sole = ankle - np.array([0.0, 0.0, robot.ankle_height[foot]])
    surface, distance = nearest_surface(scene, sole)
    return surface if distance <= FOOT_ON_SURFACE_TOL else None


def check_target(scene: Scene, robot, target: np.ndarray, where, field: str, frame: str) -> None:
    """Inside the domain and outside every obstacle inflated by the frame's clearance."""
    grown = scene.inflated(robot.clearance[frame])
    check_seed(grown, target, where=where, field=field, what=f"{frame} target")


def load_sequence(path: str | Path, scene: Scene, robot) -> MotionSequence:
    """Read a `*.seq.toml` and check it against `scene` and `robot` (planner_core.inputs.read_inputs
    also loads the scene and robot it names)."""
    sequence = parse_sequence(Path(path))
    check_sequence(sequence, scene, robot)
    return sequence


def check_sequence(sequence: MotionSequence, scene: Scene, robot) -> None:
    """Check a parsed sequence against its scene and robot: targets, contacts and seeds (SpecError)."""
    plan_targets(sequence, scene, robot)
    for i, seed in enumerate(sequence.seeds):
        check_seed(scene, seed.point, where=sequence.path or "sequence", field=f"seeds[{i}].point")
