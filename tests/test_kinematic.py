"""Kinematic stage: every shipped sequence plans and verifies; infeasibility is named; random
target moves give either a verified plan or an InfeasibleError; warm re-plans reuse the OCPs."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner_core.errors import InfeasibleError, SpecError
from planner_core.kinematic import KinematicPlanner, plan_kinematic
from planner_core.reach import reach_polytopes
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence, parse_sequence
from planner_core.verify import verify_kinematic

from conftest import EXTERNAL_MODELS, missing_models_reason, shared_robot_path

SEQUENCES = Path(__file__).resolve().parents[1] / "environments" / "sequences"


def inputs(path: Path):
    parsed = parse_sequence(path)
    search = shared_robot_path()
    if parsed.robot in EXTERNAL_MODELS and search is None:
        pytest.skip(missing_models_reason(parsed.robot))
    scene = load_scene(parsed.environment)
    robot = load_robot(parsed.robot, search_path=search)
    return scene, robot, load_sequence(path, scene, robot)


@pytest.fixture(scope="module")
def g1_knee_knocker():
    return inputs(SEQUENCES / "g1_knee_knocker.seq.toml")


@pytest.mark.parametrize("path", sorted(SEQUENCES.glob("*.seq.toml")), ids=lambda p: p.stem)
def test_shipped_sequence_plans_and_verifies(path):
    scene, robot, sequence = inputs(path)
    plan = plan_kinematic(scene, robot, sequence)
    report = verify_kinematic(plan, scene, robot, reach_polytopes(robot))
    assert report.passed, report.table()
    assert plan.solvers["bezier"] == "CLARABEL" and plan.solvers["polygonal"] == "CLARABEL"
    # every piece lies in a region grown for its own frame
    for frame, trajectory in plan.trajectories.items():
        assert {p.region for p in trajectory.pieces} <= set(plan.frame_regions[frame])
    # the relaxed knee–foot link stays close to the real one (never sags onto the foot)
    times = np.linspace(0.0, plan.duration, 1501)
    for foot, knee in (("LF", "LK"), ("RF", "RK")):
        distance = np.linalg.norm(plan.trajectories[foot].position(times) - plan.trajectories[knee].position(times), axis=1)
        assert distance.min() >= 0.75 * robot.knee_foot_length[foot], (foot, distance.min())


def test_bezier_curves_are_continuous_to_second_order(g1_knee_knocker):
    scene, robot, sequence = g1_knee_knocker
    plan = plan_kinematic(scene, robot, sequence)
    for trajectory in plan.trajectories.values():
        for left, right in zip(trajectory.pieces[:-1], trajectory.pieces[1:]):
            for order in range(3):
                a = left.derivative(left.t1, order)[0]
                b = right.derivative(right.t0, order)[0]
                assert np.allclose(a, b, atol=1e-5 * (10 ** order)), (trajectory.frame, order, a, b)
        assert np.allclose(trajectory.velocity(0.0), 0.0, atol=1e-6)
        assert np.allclose(trajectory.velocity(plan.duration), 0.0, atol=1e-6)


def with_target(sequence, segment: int, frame: str, target):
    segments = list(sequence.segments)
    motion = dict(segments[segment].motion)
    motion[frame] = np.asarray(target, dtype=float)
    segments[segment] = dataclasses.replace(segments[segment], motion=MappingProxyType(motion))
    return dataclasses.replace(sequence, segments=tuple(segments))


def test_out_of_reach_hand_is_named(g1_knee_knocker):
    scene, robot, sequence = g1_knee_knocker
    # the left hand sent 0.6 m behind the robot while the torso stays put (T no longer in motion
    # in segment 1): outside the hand's reach polytope
    far = with_target(sequence, 0, "LH", [-0.6, 0.33, 0.95])
    far = dataclasses.replace(far, segments=(dataclasses.replace(far.segments[0], motion=MappingProxyType({"LH": far.segments[0].motion["LH"]})),) + far.segments[1:])
    with pytest.raises(InfeasibleError) as caught:
        plan_kinematic(scene, robot, far)
    error = caught.value
    assert error.violations, str(error)
    named = {(v.segment, v.frame, v.family): v.amount for v in error.violations}
    # the hand is out of reach from segment 1 on (it stays there, beside no surface, while the torso
    # moves on): the elastic re-solve spreads the slack over its segments
    reach = [amount for (segment, frame, family), amount in named.items() if frame == "LH" and family == "outside its reach polytope"]
    assert reach and max(reach) > 0.01 and (0, "LH", "outside its reach polytope") in named, str(error)
    assert all(amount > 0 for amount in named.values())
    assert "segment 1, LH: outside its reach polytope by" in str(error)


def test_warm_replan_reuses_the_compiled_problems(g1_knee_knocker):
    scene, robot, sequence = g1_knee_knocker
    planner = KinematicPlanner(scene, robot)
    first = planner.plan(sequence)
    compiled = planner._compiled[1]
    moved = with_target(sequence, 0, "LH", np.asarray(sequence.segments[0].motion["LH"]) + [0.0, 0.0, 0.05])
    second = planner.plan(moved)
    assert planner._compiled[1] is compiled  # same layout: parameters changed, nothing rebuilt
    assert second.solvers["polygonal"] == "kept (same layout)" and second.solvers["bezier"] == "CLARABEL"
    end = second.trajectories["LH"].position(sequence.times[1])[0]
    assert np.linalg.norm(end - (np.asarray(first.planned.targets[0]["LH"]) + [0, 0, 0.05])) < 1e-4
    assert verify_kinematic(second, scene, robot, reach_polytopes(robot)).passed


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.tuples(*(st.floats(-0.25, 0.25) for _ in range(3))))
def test_random_target_moves_give_a_verified_plan_or_a_named_infeasibility(g1_knee_knocker, delta):
    scene, robot, sequence = g1_knee_knocker
    target = np.asarray(sequence.segments[0].motion["LH"]) + np.asarray(delta)
    moved = with_target(sequence, 0, "LH", target)
    try:
        load_sequence(sequence.path, scene, robot)  # the file itself is valid
        plan = plan_kinematic(scene, robot, moved)
    except InfeasibleError as error:
        assert error.violations or "relaxed" in str(error)
        return
    except SpecError as error:  # a moved target inside an inflated obstacle or outside the domain
        assert "LH target" in str(error) or "LH" in error.field
        return
    report = verify_kinematic(plan, scene, robot, reach_polytopes(robot))
    assert report.passed, report.table()


def test_warm_resolve_matches_a_full_solve_of_the_same_problem(g1_knee_knocker):
    """The working-set re-solve on the reduced problem gives the full problem's optimum."""
    scene, robot, sequence = g1_knee_knocker
    planner = KinematicPlanner(scene, robot)
    planner.plan(sequence)
    for delta in ([0.0, 0.0, 0.05], [0.005, -0.01, -0.08]):  # both keep the layout (and the hold on the jamb)
        moved = with_target(sequence, 0, "LH", np.asarray(sequence.segments[0].motion["LH"]) + delta)
        warm = planner.plan(moved)
        assert warm.solvers["polygonal"] == "kept (same layout)"
        bezier = planner._compiled[1]
        warm_points = {f: v.value.copy() for f, v in bezier.control.items()}
        warm_cost = bezier.problem.objective.value
        bezier.problem.solve(solver="CLARABEL", tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9)
        assert abs(warm_cost - bezier.problem.value) <= 1e-4 * abs(bezier.problem.value)
        worst = max(np.abs(warm_points[f] - v.value).max() for f, v in bezier.control.items())
        assert worst < 2e-3, f"control points differ by {worst:.2e} m"
        for constraint in bezier.problem.constraints:
            assert constraint.violation().max(initial=0.0) < 1e-6


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(*(st.floats(-0.15, 0.15) for _ in range(3))), min_size=2, max_size=4))
def test_a_live_planner_after_random_moves_gives_verified_plans_or_named_infeasibility(g1_knee_knocker, deltas):
    """Drag-like edits through one KinematicPlanner (warm working-set re-solves, fallbacks)."""
    scene, robot, sequence = g1_knee_knocker
    planner = KinematicPlanner(scene, robot)
    planner.plan(sequence)
    target = np.asarray(sequence.segments[2].motion["RH"], dtype=float)
    for delta in deltas:
        target = target + np.asarray(delta)
        try:
            plan = planner.plan(with_target(sequence, 2, "RH", target))
        except InfeasibleError as error:
            assert error.violations or "relaxed" in str(error)
            continue
        except SpecError as error:  # moved into an inflated obstacle or out of the domain
            assert "RH" in str(error)
            continue
        report = verify_kinematic(plan, scene, robot, reach_polytopes(robot))
        assert report.passed, report.table()
