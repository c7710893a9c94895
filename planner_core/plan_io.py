"""Plan ⇄ JSON (DESIGN.md's plan format, version 1)."""

from __future__ import annotations

import json
from pathlib import Path
from types import MappingProxyType

from .errors import SpecError
from .files import atomic_write_text
from .frames import FRAMES
from .geometry import frozen_array
from .iris import Region
from .kinematic.result import ORIGINS, BezierPiece, FrameTrajectory, KinematicPlan, PlacedSeed
from .kinematic.solvers import SolveStatus
from .sequence import plan_targets, sequence_from_table, sequence_to_table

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


def read_plan_document(path: str | Path) -> dict:
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except FileNotFoundError:
        raise SpecError(path, "<file>", "file not found") from None
    except json.JSONDecodeError as error:
        raise SpecError(path, "<file>", f"not valid JSON: {error}") from None
    if document.get("version") != VERSION:
        raise SpecError(path, "version", f"expected plan format version {VERSION}, got {document.get('version')!r}")
    for key in ("robot", "environment", "sequence", "regions", "kinematic"):
        if key not in document:
            raise SpecError(path, key, "missing field")
    return document


def kinematic_plan_from_dict(document: dict, path: str | Path, scene, robot) -> KinematicPlan:
    """Rebuild the KinematicPlan of a plan document (regions, curves, and the sequence's targets)."""
    sequence = sequence_from_table(document["sequence"], Path(path))
    regions = tuple(
        Region(A=frozen_array(r["A"]), b=frozen_array(r["b"]), C=frozen_array(r["C"]), d=frozen_array(r["d"]),
               seed=frozen_array(r["seed"]), iterations=int(r["iterations"]), clearance=float(r["clearance"]))
        for r in document["regions"]
    )
    kinematic = document["kinematic"]
    trajectories = {}
    for frame in FRAMES:
        if frame not in kinematic["frames"]:
            raise SpecError(path, f"kinematic.frames.{frame}", "missing frame")
        pieces = tuple(
            BezierPiece(float(p["t0"]), float(p["t1"]), int(p["region"]), frozen_array(p["control_points"]))
            for p in kinematic["frames"][frame]
        )
        trajectories[frame] = FrameTrajectory(frame, pieces)
    return KinematicPlan(
        seeds=read_seeds(document.get("seeds", []), path, len(regions)),
        robot=document["robot"], environment=document["environment"], sequence=sequence,
        planned=plan_targets(sequence, scene, robot), regions=regions,
        frame_regions=MappingProxyType({f: tuple(v) for f, v in kinematic.get("frame_regions", {}).items()}),
        trajectories=MappingProxyType(trajectories), timings_s=MappingProxyType(kinematic.get("timings_s", {})),
        solvers=MappingProxyType(kinematic.get("solvers", {})), status=_status(kinematic, path),
    )


def _status(kinematic: dict, path: str | Path) -> SolveStatus:
    value = kinematic.get("status", SolveStatus.OPTIMAL.value)
    try:
        return SolveStatus(value)
    except ValueError:
        known = ", ".join(status.value for status in SolveStatus)
        raise SpecError(path, "kinematic.status", f"unknown status {value!r} (known: {known})") from None


def read_seeds(entries, path: str | Path, region_count: int) -> tuple[PlacedSeed, ...]:
    """The plan's `seeds` (absent in plans written before they were recorded: none)."""
    seeds = []
    for i, entry in enumerate(entries):
        try:
            seed = PlacedSeed(str(entry["frame"]), frozen_array(entry["point"]), str(entry["origin"]), int(entry["region"]))
        except (KeyError, TypeError, ValueError) as error:
            raise SpecError(path, f"seeds[{i}]", f"expected frame, point, origin and region: {error}") from None
        if seed.frame not in FRAMES or seed.origin not in ORIGINS or not 0 <= seed.region < region_count or seed.point.shape != (3,):
            raise SpecError(path, f"seeds[{i}]", f"frame {seed.frame!r} (one of {', '.join(FRAMES)}), origin {seed.origin!r} "
                            f"(one of {', '.join(ORIGINS)}), region {seed.region} (0..{region_count - 1}), point of 3 numbers")
        seeds.append(seed)
    return tuple(seeds)
