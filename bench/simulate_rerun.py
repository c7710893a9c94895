"""Do two rollouts of the same plan agree? MuJoCo replays a record bit-exactly, but the controller's
QP (proxsuite, dense) may return solutions that differ in their last bits between runs on the same
inputs, and an unstable motion amplifies that.

    python bench/simulate_rerun.py [--sequence ergocub_knee_knocker] [--seconds 4] [--runs 3] [--plans DIR]

Rolls the first SECONDS of the cached dynamic plan (bench/simulate.py's DIR/<sequence>.plan.json,
planned there if missing) out RUNS times in one process and prints, for each run against the first,
the first control step whose torques differ, the largest difference at that step (N·m) and over the
whole run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.simulate import dynamic_plan  # noqa: E402
from planner_core.dynamic.result import DynamicPlan  # noqa: E402
from planner_core.plan_io import read_plan_document  # noqa: E402
from planner_core.robot import load_robot  # noqa: E402
from planner_core.scene import load_scene  # noqa: E402
from planner_core.simulate import simulate  # noqa: E402


def rollout(plan, robot, scene, seconds: float):
    clock = {"t": 0.0}
    return simulate(plan, robot, scene, progress=lambda t, _: clock.update(t=t), cancel=lambda: clock["t"] >= seconds)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequence", default="ergocub_knee_knocker")
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--plans", default="/tmp/mcplan-plans")
    parser.add_argument("--robot-path", default=None)
    args = parser.parse_args()
    path = dynamic_plan(args.sequence, Path(args.plans), args.robot_path)
    plan = DynamicPlan.from_json_dict(read_plan_document(path)["dynamic"])
    robot, scene = load_robot(plan.robot, search_path=args.robot_path), load_scene(plan.environment)
    reference = rollout(plan, robot, scene, args.seconds)
    first, dt = reference.ctrl, reference.timestep
    for run in range(1, args.runs):
        ctrl = rollout(plan, robot, scene, args.seconds).ctrl
        n = min(len(first), len(ctrl))
        difference = np.abs(first[:n] - ctrl[:n]).max(axis=1)
        steps = np.flatnonzero(difference > 0.0)
        if len(steps) == 0:
            print(f"run {run}: identical to run 0 over {n} steps")
        else:
            k = int(steps[0])
            print(f"run {run}: first differs at step {k} (t = {k * dt:.3f} s) by {difference[k]:.1e} N·m; "
                  f"largest difference {difference.max():.1e} N·m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
