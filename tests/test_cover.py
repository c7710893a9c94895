"""The IRIS cover of each frame's free space: given seeds always count, automatic seeds connect every
leg the free space connects, and a passage too narrow for a frame is named."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from planner_core.errors import InfeasibleError, SpecError
from planner_core.free_space import clearance_grid, free_path
from planner_core.geometry import Polytope
from planner_core.kinematic import KinematicOptions, KinematicPlanner
from planner_core.kinematic import regions as regions_module
from planner_core.kinematic.solvers import KEPT
from planner_core.plan_io import kinematic_plan_from_dict, read_plan_document, write_plan
from planner_core.reach import reach_polytopes
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import SeedSpec, load_sequence, plan_targets, sequence_from_table
from planner_core.verify import verify_kinematic

from test_kinematic import SEQUENCES
from test_kinematic import with_target

DOORWAY = np.array([0.355, 0.0, 1.0])   # in the knee-knocker's doorway, above the sill
NO_COVER = KinematicOptions(auto_seeds=0)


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


def test_the_unseeded_knee_knocker_plans_with_automatic_seeds(unseeded):
    scene, robot, sequence = unseeded
    plan = KinematicPlanner(scene, robot).plan(sequence)
    assert verify_kinematic(plan, scene, robot, reach_polytopes(robot)).passed
    auto = [s for s in plan.seeds if s.origin == "auto"]
    assert auto and len(auto) == len(plan.seeds)   # no given seeds: every listed one is automatic
    for seed in auto:   # each auto seed's region holds it, is its frame's and keeps its clearance
        region = plan.regions[seed.region]
        assert seed.region in plan.frame_regions[seed.frame] and np.allclose(region.seed, seed.point)
        assert scene.inflated(robot.clearance[seed.frame]).obstacle_containing(seed.point) is None
    used = {p.region for p in plan.trajectories["LF"].pieces}
    assert used & {s.region for s in auto if s.frame == "LF"}   # the foot crosses through one


def narrow_sill_scene():
    """The knee-knocker with its sill raised to 8 cm under the header: an opening 8 cm tall,
    narrower than the 10 cm (twice 5 cm) the G1 foot needs."""
    base = load_scene("knee_knocker")
    obstacles = []
    for obstacle in base.obstacles:
        if obstacle.name == "sill":
            vertices = obstacle.vertices.copy()
            vertices[vertices[:, 2] > 0.2, 2] = 1.77
            obstacle = dataclasses.replace(obstacle, polytope=Polytope.from_vertices(vertices))
        obstacles.append(obstacle)
    return dataclasses.replace(base, obstacles=tuple(obstacles), seeds=())


def test_a_passage_narrower_than_the_clearance_is_named():
    robot = load_robot("g1")
    scene = narrow_sill_scene()
    # 10 cm further back than the scene's start: standing there, G1's hands are clear of the raised sill
    table = {"robot": "g1", "environment": "knee_knocker", "start": {"xy": [-0.1, 0.0], "yaw": 0.0},
             "segments": [{"duration": 3.0, "motion": {"LF": [0.52, 0.12, 0.0]}}]}
    sequence = sequence_from_table(table, Path("narrow.seq.toml"))
    with pytest.raises(InfeasibleError) as caught:
        KinematicPlanner(scene, robot).plan(sequence)
    message = str(caught.value)
    assert "LF: no passage from" in message and "wider than 10 cm" in message, message
    near = re.search(r"narrowest point is near \(([-\d.]+), ([-\d.]+), ([-\d.]+)\)", message)
    x, _, z = (float(v) for v in near.groups())
    # the slot between the raised sill's top (1.77) and the header (1.85), at the door plane
    assert 0.25 <= x <= 0.45 and 1.73 <= z <= 1.89, message
    [violation] = caught.value.violations
    assert violation.frame == "LF" and violation.segment == 0 and violation.amount > 0
    assert np.allclose(violation.point, (x, violation.point[1], z), atol=0.006)    # the workbench marks it there


def test_free_space_grid_agrees_with_the_inflated_scene():
    """φ > r exactly where Scene.inflated(r) has no obstacle, at every voxel centre; a free path
    steps one voxel at a time through such points."""
    scene = load_scene("knee_knocker")
    grid = clearance_grid(scene)
    flat = np.arange(grid.phi.size)[:: 97]
    points = grid.centre(flat)
    for clearance in (0.05, 0.15):
        inflated = scene.inflated(clearance)
        outside = np.array([inflated.obstacle_containing(p) is None for p in points])
        phi = grid.phi.flat[flat]
        decided = np.abs(phi - clearance) > 1e-9
        assert np.array_equal((phi > clearance)[decided], outside[decided])
    start, goal = np.array([0.018, 0.119, 0.053]), np.array([0.52, 0.12, 0.053])
    path = free_path(scene, 0.05, start, goal)
    assert np.linalg.norm(path[0] - start) < 2 * grid.step and np.linalg.norm(path[-1] - goal) < 2 * grid.step
    assert np.allclose(np.linalg.norm(np.diff(path, axis=0), axis=1), grid.step)
    inflated = scene.inflated(0.05)
    assert all(inflated.obstacle_containing(p) is None for p in path)
    assert path[:, 2].max() > 0.45   # over the 40 cm sill with the foot's 5 cm


def test_the_plan_json_keeps_the_seeds_and_their_origins(unseeded, tmp_path):
    scene, robot, sequence = unseeded
    seeded = dataclasses.replace(sequence, seeds=(SeedSpec(point=DOORWAY, frames=frozenset({"LH"})),))
    plan = KinematicPlanner(scene, robot).plan(seeded)
    assert {s.origin for s in plan.seeds} == {"auto", "sequence"}
    write_plan(tmp_path / "plan.json", plan)
    document = read_plan_document(tmp_path / "plan.json")
    back = kinematic_plan_from_dict(document, tmp_path / "plan.json", scene, robot)
    assert [(s.frame, s.origin, s.region) for s in back.seeds] == [(s.frame, s.origin, s.region) for s in plan.seeds]
    assert all(np.array_equal(a.point, b.point) for a, b in zip(back.seeds, plan.seeds))
    document["seeds"][0]["origin"] = "guessed"
    with pytest.raises(SpecError, match=r"seeds\[0\].*origin 'guessed'"):
        kinematic_plan_from_dict(document, tmp_path / "plan.json", scene, robot)


def test_a_5cm_move_reuses_the_automatic_seeds(unseeded, monkeypatch):
    """The live loop: after the first plan placed its automatic seeds, moving the left foot and
    knee targets (or a hand target) by 5 cm re-plans from the cached seeds, without a new
    free-space search, and keeps the layout (the warm working-set re-solve)."""
    scene, robot, sequence = unseeded
    planner = KinematicPlanner(scene, robot)
    first = planner.plan(sequence)
    auto = [(s.frame, tuple(s.point)) for s in first.seeds if s.origin == "auto"]

    def no_search(*_):
        raise AssertionError("a 5 cm move searched the free space again")

    monkeypatch.setattr(regions_module, "free_path", no_search)
    def moved(sequence, segment, frame, delta):
        return with_target(sequence, segment, frame, np.asarray(sequence.segments[segment].motion[frame]) + delta)

    step = np.array([0.05, 0.0, 0.0])
    leg = moved(moved(sequence, 1, "LF", step), 1, "LK", step)
    for edited in (leg, moved(sequence, 0, "LH", np.array([0.0, 0.0, 0.05]))):
        plan = planner.plan(edited)
        assert [(s.frame, tuple(s.point)) for s in plan.seeds if s.origin == "auto"] == auto
        assert plan.solvers["polygonal"] == KEPT
        assert verify_kinematic(plan, scene, robot, reach_polytopes(robot)).passed


def test_dragging_a_seed_whose_region_no_path_uses_keeps_the_compiled_problems(unseeded):
    """A seed for LH (second-to-last frame: its new region shifts RH's region indices) moved by
    5 cm regrows its region, but the paths do not use it: the layout is kept and every piece
    still refers to the region that holds its control points."""
    scene, robot, sequence = unseeded
    planner = KinematicPlanner(scene, robot)
    point = np.asarray(planner.plan(sequence).planned.start["LH"]) + np.array([0.0, 0.0, 0.25])
    for move, shift in enumerate((0.0, 0.05, 0.0)):
        seed = SeedSpec(point=point + np.array([shift, 0.0, 0.0]), frames=frozenset({"LH"}))
        plan = planner.plan(dataclasses.replace(sequence, seeds=(seed,)))
        [own] = [s for s in plan.seeds if s.origin == "sequence"]
        assert np.allclose(plan.regions[own.region].seed, seed.point)
        for frame, trajectory in plan.trajectories.items():
            for piece in trajectory.pieces:
                assert piece.region in plan.frame_regions[frame]
                assert plan.regions[piece.region].contains(piece.control_points, tol=1e-6).all()
        assert verify_kinematic(plan, scene, robot, reach_polytopes(robot)).passed
        assert plan.solvers["polygonal"] == KEPT, move
