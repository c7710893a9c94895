"""The IRIS cover of each frame's free space: given seeds always count, automatic seeds connect every
leg the free space connects, and a passage too narrow for a frame is named."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner_core.errors import InfeasibleError
from planner_core.kinematic import KinematicOptions, KinematicPlanner
from planner_core.reach import reach_polytopes
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import SeedSpec, load_sequence, plan_targets
from planner_core.verify import verify_kinematic

from test_kinematic import SEQUENCES

DOORWAY = np.array([0.355, 0.0, 1.0])   # in the knee-knocker's doorway, above the sill
NO_COVER = KinematicOptions(bridge_attempts=0)


@pytest.fixture(scope="module")
def unseeded():
    """G1, the knee-knocker scene and the G1 crossing, both without their [[seeds]]."""
    robot = load_robot("g1")
    scene = dataclasses.replace(load_scene("knee_knocker"), seeds=())
    sequence = load_sequence(SEQUENCES / "g1_knee_knocker.seq.toml", scene, robot)
    return scene, robot, dataclasses.replace(sequence, seeds=())


def test_a_seed_inside_a_region_gets_its_own_and_connects_the_legs(unseeded):
    scene, robot, sequence = unseeded
    with pytest.raises(InfeasibleError, match="no collision-free region path"):
        KinematicPlanner(scene, robot, NO_COVER).plan(sequence)
    # the doorway point lies deep inside a knee region grown from the start or a target: before,
    # a seed there was dropped as already covered
    knees = KinematicPlanner(scene, robot, NO_COVER).grow_regions(plan_targets(sequence, scene, robot))["LK"]
    assert max(float(np.min(r.b - r.A @ DOORWAY)) for r in knees.regions) > NO_COVER.min_overlap
    seeded = dataclasses.replace(sequence, seeds=(SeedSpec(point=DOORWAY, frames=frozenset()),))
    plan = KinematicPlanner(scene, robot, NO_COVER).plan(seeded)
    assert verify_kinematic(plan, scene, robot, reach_polytopes(robot)).passed
    for frame in ("LK", "LF"):   # the seed's own region, and the legs go through it
        own = [i for i in plan.frame_regions[frame] if np.allclose(plan.regions[i].seed, DOORWAY)]
        assert len(own) == 1
        assert own[0] in {p.region for p in plan.trajectories[frame].pieces}


def test_an_identical_seed_grows_no_second_region(unseeded):
    scene, robot, sequence = unseeded
    twice = dataclasses.replace(sequence, seeds=(SeedSpec(DOORWAY, frozenset()), SeedSpec(DOORWAY.copy(), frozenset())))
    regions = KinematicPlanner(scene, robot, NO_COVER).grow_regions(plan_targets(twice, scene, robot))
    for frame, frame_regions in regions.items():
        assert sum(np.allclose(r.seed, DOORWAY) for r in frame_regions.regions) == 1, frame
