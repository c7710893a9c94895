"""Kinematic-stage benchmark: cold plan time per robot and warm re-plans, as JSON.

    python bench/kinematic.py [--robots g1 valkyrie ergocub talos] [--repeats 7]

Cold: the median of 3 plans, each by a fresh KinematicPlanner on a freshly loaded scene (IRIS,
building both OCPs, solving); reach polytopes come from their cache, as in any session after the
first (the last cold plan's stage times are printed). Warm: the same planner after moving one target by
5 cm (alternately ±), or after moving an extra IRIS seed by 5 cm; medians of `repeats` runs.
Targets on the G1 knee-knocker: cold <= 1.0 s, warm <= 100 ms.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from types import MappingProxyType

import numpy as np

from planner_core.kinematic import KinematicPlanner
from planner_core.reach import reach_polytopes
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import SeedSpec, load_sequence, parse_sequence
from planner_core.verify import verify_kinematic

SEQUENCES = Path(__file__).resolve().parents[1] / "environments" / "sequences"


def moved_target(sequence, segment: int, frame: str, delta: np.ndarray):
    segments = list(sequence.segments)
    motion = dict(segments[segment].motion)
    motion[frame] = np.asarray(motion[frame]) + delta
    segments[segment] = dataclasses.replace(segments[segment], motion=MappingProxyType(motion))
    return dataclasses.replace(sequence, segments=tuple(segments))


def with_seed(sequence, point: np.ndarray):
    return dataclasses.replace(sequence, seeds=sequence.seeds + (SeedSpec(point=point, frames=frozenset({"LH"})),))


def cold_split(t) -> dict:
    """A cold plan's time as IRIS (with region sequencing), building (CVXPY problems and their
    canonicalisation, time distribution) and solving (inside Clarabel)."""
    solving = t.get("polygonal_solver", 0.0) + t.get("bezier_solver", 0.0)
    return {"iris": round(t["iris"], 3), "building": round(t["polygonal"] + t["bezier"] - solving, 3),
            "solving": round(solving, 3)}


def bench_robot(name: str, repeats: int, search_path: str | None, cold_runs: int = 3) -> dict:
    path = SEQUENCES / f"{name}_knee_knocker.seq.toml"
    parsed = parse_sequence(path)
    scene = load_scene(parsed.environment)
    robot = load_robot(parsed.robot, search_path=search_path)
    sequence = load_sequence(path, scene, robot)
    reach_polytopes(robot)  # cached on disk; loading it is not part of planning

    cold_times = []
    for _ in range(cold_runs):   # each from nothing: a freshly loaded scene and a new planner
        scene = load_scene(parsed.environment)
        started = time.perf_counter()
        planner = KinematicPlanner(scene, robot)
        plan = planner.plan(sequence)
        cold_times.append(time.perf_counter() - started)
    report = verify_kinematic(plan, scene, robot, reach_polytopes(robot))

    segment, frame = next((j, f) for j, s in enumerate(sequence.segments) for f in ("LH", "RH") if f in s.motion)
    target_times, verified = [], True
    for k in range(repeats):
        moved = moved_target(sequence, segment, frame, np.array([0.0, 0.0, 0.05 if k % 2 == 0 else -0.05]))
        started = time.perf_counter()
        replanned = planner.plan(moved)
        target_times.append(time.perf_counter() - started)
        verified &= verify_kinematic(replanned, scene, robot, reach_polytopes(robot)).passed

    seed = np.asarray(plan.planned.start["LH"]) + np.array([0.0, 0.0, 0.25])
    seed_times = []
    for k in range(repeats):
        moved = with_seed(sequence, seed + np.array([0.05 * (k % 2), 0.0, 0.0]))
        started = time.perf_counter()
        planner.plan(moved)
        seed_times.append(time.perf_counter() - started)
    return {
        "cold_median_s": round(float(np.median(cold_times)), 3),
        "cold_runs_s": [round(t, 3) for t in cold_times],
        "cold_stages_s": {k: round(v, 3) for k, v in plan.timings_s.items()},
        "cold_split_s": cold_split(plan.timings_s),
        "solvers": dict(plan.solvers),
        "verify_passed": report.passed,
        "warm_target_move_median_ms": round(1e3 * float(np.median(target_times)), 1),
        "warm_target_moves_verified": bool(verified),
        "warm_seed_move_median_ms": round(1e3 * float(np.median(seed_times)), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["g1", "valkyrie", "ergocub", "talos"])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--robot-path", default=None, help="model search path (default: $MCPLAN_ROBOT_PATH)")
    args = parser.parse_args()
    results = {name: bench_robot(name, args.repeats, args.robot_path) for name in args.robots}
    results["targets"] = {"g1_cold_s": 1.0, "g1_warm_ms": 100.0}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
