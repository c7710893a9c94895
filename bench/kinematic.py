"""Kinematic-stage benchmark: cold plan time per robot and warm re-plans, as JSON.

    python bench/kinematic.py [--robots g1 valkyrie ergocub talos] [--repeats 7]
    python bench/kinematic.py --doors [--repeats 5]     # G1 on the generated doors (bench/doors.py)

Cold: the median of 3 plans, each by a fresh KinematicPlanner on a freshly loaded scene (IRIS,
building both OCPs, solving); reach polytopes come from their cache, as in any session after the
first (the last cold plan's stage times are printed). Warm: the same planner after moving one target by
5 cm (alternately ±), or after moving an extra IRIS seed by 5 cm; medians of `repeats` runs.
Targets on the G1 knee-knocker: cold <= 1.0 s, warm <= 100 ms.

--doors: the G1 crossing of every door of bench/doors.py's family (no seeds anywhere): the cold plan
of each (one run, a fresh scene and planner; verified), the warm re-plans after moving the
left-hand target by 5 cm (median of `repeats`; verified), the automatic seeds placed, and the
medians over the family. Targets: cold <= 1.5 s, warm <= 100 ms.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path
from types import MappingProxyType

import numpy as np

from planner_core.kinematic import KinematicPlanner
from planner_core.kinematic.solvers import KEPT
from planner_core.reach import reach_polytopes
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import SeedSpec, load_sequence, parse_sequence
from planner_core.verify import verify_kinematic

sys.path.insert(0, str(Path(__file__).resolve().parent))
from doors import family, write_door  # noqa: E402  (bench/doors.py, next to this file)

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


def bench_door(door, folder: Path, robot, repeats: int) -> dict:
    path = write_door(door, folder)
    scene = load_scene(parse_sequence(path).environment)
    sequence = load_sequence(path, scene, robot)
    started, cpu = time.perf_counter(), time.process_time()
    planner = KinematicPlanner(scene, robot)
    plan = planner.plan(sequence)
    cold, cold_cpu = time.perf_counter() - started, time.process_time() - cpu
    verified = verify_kinematic(plan, scene, robot, reach_polytopes(robot)).passed
    warm, warm_cpu, kept = [], [], True
    for k in range(repeats):
        moved = moved_target(sequence, 0, "LH", np.array([0.0, 0.0, 0.05 if k % 2 == 0 else -0.05]))
        started, cpu = time.perf_counter(), time.process_time()
        replanned = planner.plan(moved)
        warm.append(time.perf_counter() - started)
        warm_cpu.append(time.process_time() - cpu)
        kept &= replanned.solvers["polygonal"] == KEPT
        verified &= verify_kinematic(replanned, scene, robot, reach_polytopes(robot)).passed
    return {"cold_s": round(cold, 3), "cold_cpu_s": round(cold_cpu, 3), "cold_iris_s": round(plan.timings_s["iris"], 3),
            "warm_median_ms": round(1e3 * float(np.median(warm)), 1),
            "warm_cpu_median_ms": round(1e3 * float(np.median(warm_cpu)), 1), "verified": bool(verified),
            "warm_kept_layout": bool(kept), "auto_seeds": sum(s.origin == "auto" for s in plan.seeds)}


def bench_doors(repeats: int, names: list[str] | None) -> dict:
    """Wall and CPU times (process_time: this process's CPU, which a loaded machine does not
    inflate the way it inflates wall time) of the family's plans."""
    robot = load_robot("g1")
    reach_polytopes(robot)
    chosen = [door for door in family() if not names or door.name in names]
    with tempfile.TemporaryDirectory() as folder:
        doors = {door.name: bench_door(door, Path(folder), robot, repeats) for door in chosen}
    rows = list(doors.values())
    median = lambda key: round(float(np.median([r[key] for r in rows])), 3)  # noqa: E731
    return {
        "doors": doors,
        **{f"{key}_median": median(key) for key in ("cold_s", "cold_cpu_s", "cold_iris_s", "warm_median_ms", "warm_cpu_median_ms")},
        "cold_max_s": max(r["cold_s"] for r in rows),
        "warm_max_ms": max(r["warm_median_ms"] for r in rows),
        "all_verified": all(r["verified"] for r in rows),
        "targets": {"cold_s": 1.5, "warm_ms": 100.0},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["g1", "valkyrie", "ergocub", "talos"])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--doors", action="store_true", help="the generated door family instead (G1, no seeds)")
    parser.add_argument("--door", nargs="+", default=None, help="with --doors: only these doors (e.g. door_s35_w65_h175)")
    parser.add_argument("--robot-path", default=None, help="model search path (default: $MCPLAN_ROBOT_PATH)")
    args = parser.parse_args()
    if args.doors:
        print(json.dumps(bench_doors(args.repeats, args.door), indent=2))
        return
    results = {name: bench_robot(name, args.repeats, args.robot_path) for name in args.robots}
    results["targets"] = {"g1_cold_s": 1.0, "g1_warm_ms": 100.0}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
