"""Hand-made kinematic plans for tests and benchmarks of the dynamic stage.

`synthetic_plan` turns a sequence (already resolved to planned frames by `plan_targets`) into a
KinematicPlan without the kinematic OCP: every frame follows a quintic "smooth step" Bézier from its
position to its segment target (zero velocity and acceleration at both ends); a swinging foot rises
`lift` metres above the straight line mid-way; frames without a target stay where they are (knees
that are not given follow their foot's displacement). It is a stand-in for `plan_kinematic` while the
real planner is not available, and a reference problem for the CI test.
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..kinematic.result import BezierPiece, FrameTrajectory, KinematicPlan
from ..scene import Scene
from ..frames import FEET, FOOT_OF, FRAMES
from ..sequence import parse_sequence, plan_targets

def smooth_step_points(p0: np.ndarray, p1: np.ndarray, lift: np.ndarray | None = None) -> np.ndarray:
    """Degree-5 control points from p0 to p1 with zero end velocity/acceleration, raised by `lift`."""
    points = np.array([p0, p0, p0, p1, p1, p1], dtype=float)
    if lift is not None:
        # Raising the two middle points by 8/5 · lift lifts the curve's mid-point by `lift`
        # (B_{2,5}(1/2) + B_{3,5}(1/2) = 20/32) and keeps the end derivatives.
        points[2] += 1.6 * lift
        points[3] += 1.6 * lift
    return points


def synthetic_plan(sequence_path: str | Path, scene: Scene, robot, lift: float = 0.06) -> KinematicPlan:
    """A KinematicPlan following each frame's targets with smooth steps (see the module docstring)."""
    sequence = parse_sequence(Path(sequence_path))
    planned = plan_targets(sequence, scene, robot)
    times = sequence.times
    position = {f: np.asarray(planned.start[f], dtype=float).copy() for f in FRAMES}
    pieces: dict[str, list[BezierPiece]] = {f: [] for f in FRAMES}
    for j, segment in enumerate(sequence.segments):
        targets = dict(planned.targets[j])
        for knee, foot in FOOT_OF.items():
            if knee not in targets and foot in targets:
                targets[knee] = position[knee] + (targets[foot] - position[foot])
        for frame in FRAMES:
            p0 = position[frame]
            p1 = np.asarray(targets.get(frame, p0), dtype=float)
            lift_vector = None
            if frame in FEET and frame in targets and np.linalg.norm(p1 - p0) > 1e-6:
                lift_vector = np.array([0.0, 0.0, lift])
            elif frame in FOOT_OF and FOOT_OF[frame] in targets and np.linalg.norm(p1 - p0) > 1e-6:
                lift_vector = np.array([0.0, 0.0, 0.5 * lift])
            pieces[frame].append(BezierPiece(t0=float(times[j]), t1=float(times[j + 1]), region=-1,
                                             control_points=smooth_step_points(p0, p1, lift_vector)))
            position[frame] = p1
    trajectories = {f: FrameTrajectory(frame=f, pieces=tuple(p)) for f, p in pieces.items()}
    return KinematicPlan(
        robot=robot.name, environment=scene.name, sequence=sequence, planned=planned, regions=(),
        frame_regions=MappingProxyType({}), trajectories=MappingProxyType(trajectories),
        timings_s=MappingProxyType({}), solvers=MappingProxyType({}), status="synthetic",
    )


def step_sequence_toml(robot, scene: Scene, step: float = 0.15, durations=(0.8, 1.0, 0.8, 1.0, 0.8),
                       foot: str = "LF") -> str:
    """A five-segment sequence: shift the torso over the stance foot, step `foot` forward by `step`,
    re-centre, bring the other foot alongside, re-centre (targets from the standing pose)."""
    start = robot.standing_frame_positions(scene.start)
    other = "RF" if foot == "LF" else "LF"
    sole = {f: start[f] - np.array([0.0, 0.0, robot.ankle_height[f]]) for f in FEET}
    torso = start["T"]

    def vec(v) -> str:
        return "[" + ", ".join(f"{float(x):.6f}" for x in v) + "]"

    over_stance = torso + np.array([0.02, 0.8 * (start[other][1] - torso[1]), -0.01])
    stepped = sole[foot] + np.array([step, 0.0, 0.0])
    over_new = torso + np.array([step, 0.8 * (start[foot][1] - torso[1]), -0.01])
    other_stepped = sole[other] + np.array([step, 0.0, 0.0])
    final = torso + np.array([step, 0.0, 0.0])
    lines = [f'robot = "{robot.name}"', f'environment = "{scene.name}"']
    segments = [
        (durations[0], f"T = {vec(over_stance)}"),
        (durations[1], f"{foot} = {vec(stepped)}, {'LK' if foot == 'LF' else 'RK'} = \"auto\""),
        (durations[2], f"T = {vec(over_new)}"),
        (durations[3], f"{other} = {vec(other_stepped)}, {'LK' if other == 'LF' else 'RK'} = \"auto\""),
        (durations[4], f"T = {vec(final)}"),
    ]
    for duration, motion in segments:
        lines += ["[[segments]]", f"duration = {duration}", f"motion = {{ {motion} }}", 'free = ["LH", "RH"]']
    return "\n".join(lines) + "\n"
