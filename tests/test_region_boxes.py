"""Boxes for the dynamic stage's region barrier: inside their polytope (all 8 corners), holding
their point, and on a real kinematic plan clear of every obstacle inflated by the frame's clearance."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_core.dynamic.region_boxes import MAX_EXTENT, box_in_polytope, frame_boxes
from planner_core.frames import FRAMES
from planner_core.kinematic import plan_kinematic
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence

from test_kinematic import SEQUENCES


def corners(lo, hi):
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000))
def test_box_is_inside_its_polytope_and_holds_the_point(seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(rng.integers(4, 20), 3))
    A /= np.linalg.norm(A, axis=1)[:, None]
    b = rng.uniform(0.05, 1.0, size=len(A))          # the origin is inside
    point = rng.uniform(-0.5, 0.5, size=3) * 0.1
    if np.any(A @ point > b):
        point = np.zeros(3)
    lo, hi = box_in_polytope(A, b, point)
    assert np.all(lo <= point + 1e-12) and np.all(point <= hi + 1e-12)
    assert (corners(lo, hi) @ A.T - b).max() <= 1e-9
    assert np.all(hi - point <= MAX_EXTENT + 1e-12) and np.all(point - lo <= MAX_EXTENT + 1e-12)
    assert np.all(hi - lo > 0.0)                     # an interior point gets a box with volume


def test_boxes_of_a_plan_are_obstacle_free():
    scene = load_scene("knee_knocker")
    robot = load_robot("g1")
    plan = plan_kinematic(scene, robot, load_sequence(SEQUENCES / "g1_knee_knocker.seq.toml", scene, robot))
    times = np.linspace(0.0, plan.sequence.times[-1], 61)
    rng = np.random.default_rng(0)
    for frame in FRAMES:
        lo, hi = frame_boxes(plan, frame, times)
        grown = scene.inflated(float(robot.clearance[frame]))
        for k in range(len(times)):
            samples = np.vstack([corners(lo[k], hi[k]), lo[k] + rng.uniform(size=(20, 3)) * (hi[k] - lo[k])])
            assert all(grown.obstacle_containing(p, tol=1e-7) is None for p in samples), (frame, times[k])
