"""planner_core.ends: where a motion must end, the rule shared by the dynamic check
`ends_past_obstacles` and the simulation's "crossed" verdict; the environments' `[end]` box."""

from __future__ import annotations

import numpy as np
import pytest

from planner_core import ends, motion_metrics
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.simulate import summary


def feet(x_left: float, x_right: float, z: float = 0.05) -> dict:
    return {"LF": np.array([x_left, 0.12, z]), "RF": np.array([x_right, -0.12, z])}


def test_without_an_end_box_the_motion_ends_beyond_the_obstacles_its_torso_crossed():
    scene = load_scene("knee_knocker")
    beyond = ends.obstacles_beyond(scene, 0.0, 0.56)
    assert beyond == pytest.approx(max(o.vertices[:, 0].max() for o in scene.obstacles if o.vertices[:, 0].min() < 0.56))
    assert ends.ends_past(scene, (0.0, 0.56), [beyond + 0.1, 0, 0.7], feet(beyond + 0.05, beyond + 0.05))
    assert not ends.ends_past(scene, (0.0, 0.56), [beyond + 0.1, 0, 0.7], feet(beyond + 0.05, beyond - 0.01))
    # moving back (-x), the motion must end short of the smallest x of the obstacles crossed
    low = ends.obstacles_beyond(scene, 0.56, -0.2)
    assert low == pytest.approx(min(o.vertices[:, 0].min() for o in scene.obstacles if o.vertices[:, 0].max() > -0.2))
    assert ends.ends_past(scene, (0.56, -0.2), [low - 0.1, 0, 0.7], feet(low - 0.05, low - 0.05))
    assert not ends.ends_past(scene, (0.56, -0.2), [low + 0.1, 0, 0.7], feet(low - 0.05, low - 0.05))


def test_high_step_rail_ends_in_its_end_box_on_the_platform():
    scene = load_scene("high_step_rail")
    assert scene.end is not None
    on_platform = feet(0.6, 0.6, z=0.40)           # ankle frames above the 0.35 m platform
    assert ends.ends_past(scene, (0.0, 0.6), [0.6, 0.0, 1.1], on_platform)
    # the old rule could not be met by a motion ending on the 1.7 m long platform
    beyond = ends.obstacles_beyond(scene, 0.0, 0.6)
    assert beyond >= 1.6
    assert not ends.ends_past(scene, (0.0, 0.6), [0.6, 0.0, 1.1], feet(0.6, 0.6, z=0.05))   # a foot left on the ground
    assert not ends.ends_past(scene, (0.0, 0.6), [0.3, 0.0, 1.1], on_platform)              # the base short of it


def test_the_check_and_the_simulation_use_the_shared_rule():
    # no copy of the rule is left in either module: both call planner_core.ends
    assert summary.obstacles_beyond is ends.obstacles_beyond and summary.ends_past is ends.ends_past
    assert motion_metrics.ends is ends


def test_ends_past_of_a_plan_counts_the_end_box():
    robot = load_robot("g1")
    scene = load_scene("high_step_rail")
    q = robot.standing_configuration(scene.start)
    lifted = q.copy()
    lifted[:3] += [0.6, 0.0, 0.35]                     # the same pose standing on the platform

    def knots(last):
        return motion_metrics.PlanKnots(t=np.array([0.0, 1.0]), q=np.array([q, last]), v=np.zeros((2, robot.model.nv)),
                                        tau=np.zeros((2, robot.model.nv - 6)), forces={}, spans=(), armature=np.zeros(0))

    assert not motion_metrics.ends_past(robot, scene, robot.model, knots(q))[0]        # still at the start
    assert motion_metrics.ends_past(robot, scene, robot.model, knots(lifted))[0]
