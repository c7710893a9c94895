"""Inverse kinematics of the kinematic guide: the pose reaches the planned frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner_core.ik import FrameFollower, guide_configuration
from planner_core.kinematic import plan_kinematic
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence

SEQUENCE = Path(__file__).resolve().parents[1] / "environments" / "sequences" / "g1_knee_knocker.seq.toml"


def test_guide_pose_reaches_the_planned_frames():
    scene, robot = load_scene("knee_knocker"), load_robot("g1")
    plan = plan_kinematic(scene, robot, load_sequence(SEQUENCE, scene, robot))
    follower = FrameFollower(robot)
    q = robot.standing_configuration(scene.start)
    start = robot.frame_positions(guide_configuration(follower, plan, 0.0, q))
    for frame, position in start.items():  # at t = 0 the references are the standing pose
        assert np.linalg.norm(position - plan.planned.start[frame]) < 2e-3, frame
    for t in np.linspace(0.0, 4.5, 31):  # left hand reaches the jamb, the left foot lifts
        q = guide_configuration(follower, plan, float(t), q)
    reached = robot.frame_positions(q)
    for frame in ("RF", "LH", "T"):  # stance foot, hand on its hold, torso
        assert np.linalg.norm(reached[frame] - plan.trajectories[frame].position([4.5])[0]) < 0.03, frame
    assert np.all(q[7:] >= robot.position_lower - 1e-9) and np.all(q[7:] <= robot.position_upper + 1e-9)
