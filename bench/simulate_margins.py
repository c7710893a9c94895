"""How close each dynamic plan rides its contact limits: the margins a tracking controller is left.

    python bench/simulate_margins.py [--sequences ...] [--plans DIR]

For each cached dynamic plan (bench/simulate.py's DIR/<sequence>.plan.json, planned there if
missing) and each contact span over its knots: a sole's centre of pressure as a fraction of the sole
patch's half length and half width (largest |x| and |y|; the dynamic stage keeps it within
1 - cop_margin = 0.9, softly), and a hand's friction use |f_t| / f_n against the surface's μ (mean
and largest). docs/simulate.md explains why the controller's limits sit at the sole's full extent and
at μ.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.simulate import SEQUENCES, dynamic_plan  # noqa: E402
from planner_core.dynamic.result import DynamicPlan  # noqa: E402
from planner_core.plan_io import read_plan_document  # noqa: E402
from planner_core.robot import load_robot  # noqa: E402
from planner_core.sequence import FEET  # noqa: E402


def span_margin(plan: DynamicPlan, robot, span) -> str:
    knots = [k for k in range(len(plan.t) - 1) if span.t0 <= plan.t[k] < span.t1]
    wrench = np.asarray(plan.forces[span.frame])[knots]
    normal = np.asarray(span.normal, dtype=float)
    fn = wrench[:, :3] @ normal
    loaded = fn > 1e-3 * robot.mass * 9.81
    if not loaded.any():
        return "unloaded"
    if span.frame in FEET:
        arm = np.asarray(robot.sole_offset[span.frame])     # foot frame -> sole centre, world axes (feet near their standing yaw)
        moment = wrench[loaded, 3:] - np.cross(arm, wrench[loaded, :3])
        cop = np.column_stack([-moment[:, 1], moment[:, 0]]) / wrench[loaded, 2:3]
        fraction = np.abs(cop) / np.asarray(robot.sole_half_extents[span.frame])
        return f"CoP max |x| {fraction[:, 0].max():.2f}, |y| {fraction[:, 1].max():.2f} of the half extents"
    tangential = np.linalg.norm(wrench[loaded, :3] - np.outer(fn[loaded], normal), axis=1) / fn[loaded]
    return f"|f_t|/f_n mean {tangential.mean():.2f}, max {tangential.max():.2f} (μ {span.mu:g})"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequences", nargs="+", default=list(SEQUENCES))
    parser.add_argument("--plans", default="/tmp/mcplan-plans")
    parser.add_argument("--robot-path", default=None)
    args = parser.parse_args()
    for sequence in args.sequences:
        path = dynamic_plan(sequence, Path(args.plans), args.robot_path)
        if not path.is_file():
            print(f"{sequence}: the dynamic stage wrote no plan")
            continue
        plan = DynamicPlan.from_json_dict(read_plan_document(path)["dynamic"])
        robot = load_robot(plan.robot, search_path=args.robot_path)
        print(f"{sequence} ({plan.status})")
        for span in plan.contacts:
            print(f"    {span.frame} {span.t0:g}-{span.t1:g} s on {span.surface}: {span_margin(plan, robot, span)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
