"""Plan ⇄ JSON (the plan format of docs/formats.md, version 1). Reading trusts nothing: every field is
checked for type, shape, range and finiteness, and a bad one is a SpecError naming it."""

from __future__ import annotations

import json
from pathlib import Path
from types import MappingProxyType

import numpy as np

from .errors import SpecError
from .files import atomic_write_text
from .frames import FRAMES
from .geometry import frozen_array
from .iris import Region
from .kinematic.result import ORIGINS, BezierPiece, FrameTrajectory, KinematicPlan, PlacedSeed
from .kinematic.solvers import SolveStatus
from .sequence import FEET, HANDS, plan_targets, sequence_from_table, sequence_to_table
from .spec import MAX_DEPTH, Fields, check_depth, read_text, shown

VERSION = 1


def plan_to_dict(plan: KinematicPlan, dynamic=None) -> dict:
    document = {
        "version": VERSION,
        "robot": plan.robot,
        "environment": plan.environment,
        "sequence": sequence_to_table(plan.sequence),
        "regions": [
            {"id": i, "A": r.A.tolist(), "b": r.b.tolist(), "seed": r.seed.tolist(), "clearance": r.clearance,
             "C": r.C.tolist(), "d": r.d.tolist(), "iterations": r.iterations}
            for i, r in enumerate(plan.regions)
        ],
        "seeds": [{"frame": s.frame, "point": s.point.tolist(), "origin": s.origin, "region": s.region} for s in plan.seeds],
        "kinematic": {
            "frames": {
                f: [{"t0": p.t0, "t1": p.t1, "region": p.region, "control_points": p.control_points.tolist()} for p in tr.pieces]
                for f, tr in plan.trajectories.items()
            },
            "frame_regions": {f: list(ids) for f, ids in plan.frame_regions.items()},
            # hand targets projected onto the surfaces they hold (sequence.HandContact), per segment
            "hand_contacts": [{hand: {"written": c.written.tolist(), "point": c.point.tolist()} for hand, c in contacts.items()}
                              for contacts in plan.planned.hand_contacts],
            "timings_s": dict(plan.timings_s),
            "solvers": dict(plan.solvers),
            "status": plan.status.value,
        },
    }
    if dynamic is not None:
        document["dynamic"] = dynamic.to_json_dict()
    return document


def write_plan(path: str | Path, plan: KinematicPlan, dynamic=None) -> None:
    """Write the plan JSON atomically (a failed write leaves an existing file untouched)."""
    atomic_write_text(path, json.dumps(plan_to_dict(plan, dynamic)))


#: Largest plan file read (bytes), and the sizes a plan document may have: regions, half-spaces per
#: region, pieces per frame, control points per piece, dynamic knots.
MAX_PLAN_BYTES = 256 << 20
MAX_REGIONS, MAX_HALFSPACES, MAX_PIECES, MAX_CONTROL_POINTS, MAX_KNOTS = 10_000, 5_000, 1_000, 32, 200_000


def read_plan_document(path: str | Path) -> dict:
    """The JSON document of a plan file, its top level checked; every problem is a SpecError naming
    the file and the field (an unusable file: `mcplan check` exits 2)."""
    path = Path(path)
    text = read_text(path, MAX_PLAN_BYTES)
    try:
        document = json.loads(text, parse_constant=lambda name: _refuse_constant(path, name))
    except json.JSONDecodeError as error:
        raise SpecError(path, "<file>", f"not valid JSON: {error}") from None
    except ValueError as error:   # an integer of more than 4,300 digits
        raise SpecError(path, "<file>", f"not a usable JSON number: {error}") from None
    except RecursionError:
        raise SpecError(path, "<file>", f"nested deeper than {MAX_DEPTH} levels") from None
    check_depth(document, path)
    if not isinstance(document, dict):
        raise SpecError(path, "<root>", f"expected a JSON object, got {type(document).__name__}")
    if document.get("version") != VERSION:
        raise SpecError(path, "version", f"expected plan format version {VERSION}, got {shown(document.get('version'))}")
    root = Fields(document, path)
    for key in ("robot", "environment"):
        root.string(key, max_length=1000)
    root.table_of("sequence")
    root.table_of("kinematic")
    if not isinstance(root.raw("regions"), list):
        raise root.error("regions", "expected a list of regions")
    return document


def _refuse_constant(path: Path, name: str):
    raise SpecError(path, "<file>", f"{name} is not a number a plan may hold")


def _array(value, shape: tuple, where, field: str) -> np.ndarray:
    """A finite float array of `shape` (None: any length, an int: that length, a (low, high) pair:
    a length in that range), or a SpecError."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(where, field, f"expected numbers of shape {shape}, got {shown(value)}") from None
    if array.ndim != len(shape):
        raise SpecError(where, field, f"expected {len(shape)} dimensions, got {array.ndim}")
    for size, want in zip(array.shape, shape):
        low, high = (want, want) if isinstance(want, int) else want
        if not low <= size <= high:
            raise SpecError(where, field, f"shape {array.shape} is not {shape}")
    if not np.all(np.isfinite(array)):
        raise SpecError(where, field, "holds a non-finite number")
    return array


def _index(value, size: int, where, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < size:
        raise SpecError(where, field, f"expected an index below {size}, got {shown(value)}")
    return value


def _region(item, where, field: str) -> Region:
    fields = Fields(item, where, field)
    A = _array(fields.raw("A"), ((1, MAX_HALFSPACES), 3), where, f"{field}.A")
    return Region(A=frozen_array(A), b=frozen_array(_array(fields.raw("b"), (len(A),), where, f"{field}.b")),
                  C=frozen_array(_array(fields.raw("C"), (3, 3), where, f"{field}.C")),
                  d=frozen_array(_array(fields.raw("d"), (3,), where, f"{field}.d")),
                  seed=frozen_array(_array(fields.raw("seed"), (3,), where, f"{field}.seed")),
                  iterations=fields.integer("iterations", minimum=0), clearance=fields.number("clearance", within=(0.0, 10.0)))


def _pieces(value, regions: int, where, field: str) -> tuple[BezierPiece, ...]:
    if not isinstance(value, list) or not 1 <= len(value) <= MAX_PIECES:
        raise SpecError(where, field, f"expected a list of 1 to {MAX_PIECES} pieces")
    pieces = []
    for i, item in enumerate(value):
        fields = Fields(item, where, f"{field}[{i}]")
        t0, t1 = fields.number("t0", within=(0.0, 1e4)), fields.number("t1", within=(0.0, 1e4))
        if not t1 > t0:
            raise fields.error("t1", f"must exceed t0 ({t0:g} s), got {t1:g} s")
        points = _array(fields.raw("control_points"), ((2, MAX_CONTROL_POINTS), 3), where, f"{field}[{i}].control_points")
        pieces.append(BezierPiece(t0, t1, _index(fields.raw("region"), regions, where, f"{field}[{i}].region"),
                                  frozen_array(points)))
    return tuple(pieces)


def kinematic_plan_from_dict(document: dict, path: str | Path, scene, robot) -> KinematicPlan:
    """Rebuild the KinematicPlan of a plan document (regions, curves, and the sequence's targets);
    a malformed document is a SpecError naming the field."""
    sequence = sequence_from_table(document["sequence"], Path(path))
    items = document["regions"]
    if len(items) > MAX_REGIONS:
        raise SpecError(path, "regions", f"more than {MAX_REGIONS} regions")
    regions = tuple(_region(r, path, f"regions[{i}]") for i, r in enumerate(items))
    kinematic = Fields(document["kinematic"], path, "kinematic")
    frames = kinematic.table_of("frames")
    trajectories = {}
    for frame in FRAMES:
        if not frames.has(frame):
            raise frames.error(frame, "missing frame")
        trajectories[frame] = FrameTrajectory(frame, _pieces(frames.raw(frame), len(regions), path, frames.name(frame)))
    frame_regions = kinematic.table_of("frame_regions", {})
    ids = {f: tuple(_index(i, len(regions), path, f"{frame_regions.name(f)}[{k}]") for k, i in enumerate(v))
           for f, v in frame_regions.table.items() if isinstance(v, list)}
    timings = kinematic.table_of("timings_s", {})
    solvers = kinematic.table_of("solvers", {})
    return KinematicPlan(
        seeds=read_seeds(document.get("seeds", []), path, len(regions)),
        robot=document["robot"], environment=document["environment"], sequence=sequence,
        planned=plan_targets(sequence, scene, robot), regions=regions,
        frame_regions=MappingProxyType(ids), trajectories=MappingProxyType(trajectories),
        timings_s=MappingProxyType({k: timings.number(k) for k in timings.table}),
        solvers=MappingProxyType({k: solvers.string(k) for k in solvers.table}),
        status=_status(kinematic.table, path),
    )


def dynamic_from_dict(document: dict, path: str | Path, robot, duration: float) -> dict:
    """The "dynamic" block of a plan document, checked against the robot (array shapes, unit
    quaternions) and the sequence (knots from 0 to its `duration` s, increasing): the arrays that
    verify_dynamic reads. A malformed block is a SpecError naming the field."""
    fields = Fields(document["dynamic"], path, "dynamic")
    t = _array(fields.raw("t"), ((2, MAX_KNOTS),), path, "dynamic.t")
    if abs(t[0]) > 1e-9 or abs(t[-1] - duration) > 1e-6:
        raise fields.error("t", f"must run from 0 to the sequence's {duration:g} s, runs {t[0]:g}..{t[-1]:g} s")
    if np.any(np.diff(t) <= 0.0):
        raise fields.error("t", "must increase")
    K, nq, nv, nu = len(t), robot.model.nq, robot.model.nv, len(robot.torque_limit)
    q = _array(fields.raw("q"), (K, nq), path, "dynamic.q")
    if np.any(np.abs(np.linalg.norm(q[:, 3:7], axis=1) - 1.0) > 1e-6):
        raise fields.error("q", "the base quaternions (q[:, 3:7]) must have unit norm")
    forces = fields.table_of("forces")
    block = {"t": t, "q": q, "v": _array(fields.raw("v"), (K, nv), path, "dynamic.v"),
             "tau": _array(fields.raw("tau"), (K, nu), path, "dynamic.tau"),
             "forces": {f: _array(forces.raw(f), (K, 6 if f in FEET else 3), path, forces.name(f)) for f in FEET + HANDS},
             "contacts": [_span(item, path, f"dynamic.contacts[{i}]") for i, item in enumerate(_list(fields, "contacts"))],
             "report": fields.table_of("report", {}).table}
    if fields.has("armature"):
        armature = _array(fields.raw("armature"), ((0, nv - 6),), path, "dynamic.armature")
        if armature.size not in (0, nv - 6) or np.any(armature < 0):
            raise fields.error("armature", f"expected {nv - 6} non-negative numbers (or none)")
        block["armature"] = armature
    return block


def _list(fields: Fields, key: str, limit: int = MAX_PIECES) -> list:
    value = fields.raw(key)
    if not isinstance(value, list) or len(value) > limit:
        raise fields.error(key, f"expected a list of at most {limit} entries")
    return value


def _span(item, where, field: str) -> dict:
    fields = Fields(item, where, field)
    frame = fields.string("frame")
    if frame not in FEET + HANDS:
        raise fields.error("frame", f"expected one of {', '.join(FEET + HANDS)}, got {shown(frame)}")
    return {"frame": frame, "t0": fields.number("t0"), "t1": fields.number("t1"), "surface": fields.string("surface", ""),
            "point": _array(fields.raw("point"), (3,), where, f"{field}.point").tolist(),
            "normal": _array(fields.raw("normal"), (3,), where, f"{field}.normal").tolist(),
            "mu": fields.number("mu")}


def _status(kinematic: dict, path: str | Path) -> SolveStatus:
    value = kinematic.get("status", SolveStatus.OPTIMAL.value)
    try:
        return SolveStatus(value)
    except ValueError:
        known = ", ".join(status.value for status in SolveStatus)
        raise SpecError(path, "kinematic.status", f"unknown status {value!r} (known: {known})") from None


def read_seeds(entries, path: str | Path, region_count: int) -> tuple[PlacedSeed, ...]:
    """The plan's `seeds` (absent in plans written before they were recorded: none)."""
    if not isinstance(entries, list) or len(entries) > MAX_REGIONS:
        raise SpecError(path, "seeds", f"expected a list of at most {MAX_REGIONS} seeds")
    seeds = []
    for i, entry in enumerate(entries):
        try:
            seed = PlacedSeed(str(entry["frame"]), frozen_array(entry["point"]), str(entry["origin"]), int(entry["region"]))
        except (KeyError, TypeError, ValueError) as error:
            raise SpecError(path, f"seeds[{i}]", f"expected frame, point, origin and region: {error}") from None
        if (seed.frame not in FRAMES or seed.origin not in ORIGINS or not 0 <= seed.region < region_count
                or seed.point.shape != (3,) or not np.all(np.isfinite(seed.point))):
            raise SpecError(path, f"seeds[{i}]", f"frame {seed.frame!r} (one of {', '.join(FRAMES)}), origin {seed.origin!r} "
                            f"(one of {', '.join(ORIGINS)}), region {seed.region} (0..{region_count - 1}), point of 3 numbers")
        seeds.append(seed)
    return tuple(seeds)
