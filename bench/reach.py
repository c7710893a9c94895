"""Reach-polytope quality per robot and frame, measured on fresh samples.

    python bench/reach.py [--robots g1 valkyrie ergocub talos] [--robot-path DIR] [--json] [--save]

For every robot: build the polytopes from the profile's samples (timed), then draw an independent set
of 10^4 configurations and report, per frame, the share of samples inside, the farthest sample outside
(cm, Euclidean), and the polytope's volume over the fresh samples' convex hull. `--save` also writes the
built polytopes to the robot's cache (what `mcplan reach` does).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from planner_core.errors import SpecError
from planner_core.reach import build_reach, reach_quality, reach_samples, save_cache
from planner_core.robot import load_robot

FRESH_SAMPLES = 10_000
FRESH_SEED = 2024  # independent of the profiles' fitting seed


def measure(name: str, robot_path: str | None, save: bool) -> list[dict]:
    robot = load_robot(name, robot_path)
    start = time.perf_counter()
    polytopes = build_reach(robot)
    build_s = time.perf_counter() - start
    if save:
        save_cache(robot, polytopes)
    fresh = reach_samples(robot, FRESH_SAMPLES, FRESH_SEED)
    rows = []
    for frame, polytope in polytopes.items():
        quality = reach_quality(polytope, fresh[frame])
        rows.append({
            "robot": name, "frame": frame, "planes": len(polytope.b), "samples": robot.reach.samples,
            "inside_pct": 100.0 * quality.inside, "max_outside_cm": 100.0 * quality.max_outside,
            "volume_ratio": quality.volume_ratio, "build_s": build_s,
        })
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["g1", "valkyrie", "ergocub", "talos"])
    parser.add_argument("--robot-path", default=None, help="model search path (default: $MCPLAN_ROBOT_PATH)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--save", action="store_true", help="write the built polytopes to the robots' caches")
    args = parser.parse_args(argv)
    rows, failures = [], []
    for name in args.robots:
        try:
            rows += measure(name, args.robot_path, args.save)
        except SpecError as error:
            failures.append(f"{name}: {error}")
    if args.json:
        print(json.dumps({"rows": rows, "failures": failures}, indent=2))
    else:
        print(f"{'robot':9s} {'frame':5s} {'planes':>6s} {'inside %':>9s} {'max out cm':>10s} {'vol/hull':>8s} {'build s':>8s}")
        for row in rows:
            print(f"{row['robot']:9s} {row['frame']:5s} {row['planes']:6d} {row['inside_pct']:9.2f} "
                  f"{row['max_outside_cm']:10.2f} {row['volume_ratio']:8.3f} {row['build_s']:8.1f}")
        for failure in failures:
            print(f"skipped {failure}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
