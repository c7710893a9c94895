"""How far a holding hand's arm can stay from a large flat face: the bound behind the clearance check.

    python bench/hold_clearance.py [--robots ergocub g1] [--joints 3] [--steps 13] [--robot-path P]

For each hand with a contact patch: the patch on a plane, its normal against the plane's (the palm
flat, as `palm_alignment` holds it), and the last `--joints` joints of the arm before the patch's
link (the wrist) swept over a grid inside their limits less `limits.joint_margin` (the barrier's
bounds). Printed: the largest, over the grid, of the least distance (m) from the plane of the arm's
links that are not the hand's (the links the clearance check holds to 1 cm), and each such link's
distance at that configuration. An unbounded plane stands for the face's interior: where this is
below the check's 1 cm, a hold can pass only with those links beyond an edge of the face.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from planner_core.collision_shapes import robot_shapes, shape_vertices  # noqa: E402
from planner_core.dynamic.options import LimitOptions  # noqa: E402
from planner_core.robot import load_robot  # noqa: E402
from planner_core.robot.joints import moved_by  # noqa: E402


def wrist_joints(model: pin.Model, joint: int, count: int) -> list[int]:
    """The last `count` actuated joints on the chain from the root to `joint` (included)."""
    chain = [j for j in model.supports[joint] if j > 1 and model.joints[j].nq == 1]
    return chain[-count:]


def hold_bound(robot, hand: str, count: int, steps: int, margin: float) -> tuple[float, dict, tuple]:
    """(best least distance (m), {link: distance (m)} there, the wrist angles (rad)) for `hand`."""
    model, data = robot.model, robot.model.createData()
    patch = model.getFrameId(robot.hand_patches[hand].frame)   # z axis: the patch's outward normal
    own = moved_by(model, patch)
    joints = wrist_joints(model, model.frames[patch].parentJoint, count)
    before = model.parents[joints[0]]                         # the forearm's joint: its links count too
    shapes = [s for s in robot_shapes(robot) if s.joint not in own and (s.joint in joints or s.joint == before)]
    vertices = [(s, shape_vertices(s.shape)) for s in shapes]
    if any(v is None for _, v in vertices):
        raise SystemExit(f"{robot.name} {hand}: a primitive shape near the wrist (not handled here)")
    index = [model.joints[j].idx_q for j in joints]
    grid = [np.linspace(model.lowerPositionLimit[i] + margin, model.upperPositionLimit[i] - margin, steps) for i in index]
    q = np.array(robot.q0, dtype=float)
    best = (-np.inf, {}, ())
    for angles in itertools.product(*grid):
        q[index] = angles
        pin.framesForwardKinematics(model, data, q)
        P = data.oMf[patch]
        distances = {}
        for shape, v in vertices:
            M = data.oMi[shape.joint] * shape.placement
            local = (v @ M.rotation.T + M.translation - P.translation) @ P.rotation   # patch frame: the plane is z = 0
            distances[shape.name] = min(distances.get(shape.name, np.inf), float(-np.max(local[:, 2])))
        least = min(distances.values())
        if least > best[0]:
            best = (least, distances, tuple(float(a) for a in angles))
    return best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["ergocub"])
    parser.add_argument("--joints", type=int, default=3, help="wrist joints swept (the last ones before the patch)")
    parser.add_argument("--steps", type=int, default=13, help="grid values per joint")
    parser.add_argument("--robot-path")
    args = parser.parse_args(argv)
    margin = LimitOptions().joint_margin
    for name in args.robots:
        robot = load_robot(name, search_path=args.robot_path)
        for hand in sorted(robot.hand_patches):
            least, distances, angles = hold_bound(robot, hand, args.joints, args.steps, margin)
            links = ", ".join(f"{link} {100 * d:.2f}" for link, d in sorted(distances.items(), key=lambda kv: kv[1]))
            print(f"{name} {hand}: palm flat on a plane, at best {100 * least:.2f} cm from it (wrist at "
                  f"{np.round(angles, 2).tolist()} rad); links (cm): {links}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
