"""The compiled backward pass (planner_core/dynamic/_riccati.cpp) against Crocoddyl's own, on the
contact problem of a short G1 step: the same gains and value functions up to rounding, infeasible
(with gaps) and feasible (BoxFDDP's box QP), for BoxFDDP and FDDP; and the solve uses it."""

from __future__ import annotations

from dataclasses import replace

import crocoddyl
import numpy as np
import pytest

from planner_core.dynamic import DynamicOptions
from planner_core.dynamic import _riccati
from planner_core.dynamic.initial import ik_configurations, ik_guess
from planner_core.dynamic.problem import ProblemBuilder
from planner_core.dynamic.synthetic import step_sequence_toml, synthetic_plan
from planner_core.robot import load_robot
from planner_core.scene import load_scene

#: Relative agreement of gains and value functions: rounding (FMA, summation order) amplified by Quu's
#: conditioning; measured 3e-10 on G1's knee-knocker problem.
RTOL = 1e-7


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    robot = load_robot("g1")
    scene = load_scene("knee_knocker")
    path = tmp_path_factory.mktemp("riccati") / "step.seq.toml"
    path.write_text(step_sequence_toml(robot, scene, step=-0.10, durations=(0.3, 0.4, 0.3, 0.4, 0.3)))
    kin = synthetic_plan(path, scene, robot)
    planning = robot.with_locked_joints(robot.dynamic_locked_joints)
    options = replace(DynamicOptions(dt=0.05), solver="boxfddp")
    builder = ProblemBuilder(kin, planning, scene, options)
    configurations = ik_configurations(builder, planning)
    dp = builder.build(collision_configurations=configurations)
    xs, us = ik_guess(dp, configurations)
    us = [np.clip(u, m.u_lb, m.u_ub) for u, m in zip(us, dp.problem.runningModels)]
    return dp, xs, us


def relative_difference(ours, theirs) -> float:
    worst = 0.0
    for a, b in zip(ours, theirs):
        a, b = np.asarray(a), np.asarray(b)
        if a.size:
            worst = max(worst, float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12)))
    return worst


def backward_pass(solver, xs, us, feasible: bool):
    solver.setCandidate(xs, us, feasible)
    solver.calcDiff()
    solver.backwardPass()
    return solver


@pytest.mark.parametrize("kind", ["SolverBoxFDDP", "SolverFDDP"])
@pytest.mark.parametrize("feasible", [False, True])
def test_backward_pass_matches_crocoddyl(problem, kind, feasible):
    dp, xs, us = problem
    theirs = backward_pass(getattr(crocoddyl, kind)(dp.problem), xs, us, feasible)
    ours = backward_pass(getattr(_riccati, kind)(dp.problem), xs, us, feasible)
    assert isinstance(ours, getattr(crocoddyl, kind))
    assert max(np.abs(k).max() for k in theirs.K if k.size) > 1.0   # gains that say something
    for name in ("K", "k", "Vxx", "Vx", "Qxx", "Qxu", "Quu", "Qx", "Qu"):
        assert relative_difference(getattr(ours, name), getattr(theirs, name)) < RTOL, name


def test_a_few_iterations_follow_crocoddyl(problem):
    """Three iterations from the guess: the same costs and step lengths (the rollouts are Crocoddyl's)."""
    dp, xs, us = problem
    runs = []
    for solver in (crocoddyl.SolverBoxFDDP(dp.problem), _riccati.SolverBoxFDDP(dp.problem)):
        log = crocoddyl.CallbackLogger()
        solver.setCallbacks([log])
        solver.solve(xs, us, 3, False, 1e-9)
        runs.append((np.array(log.costs), np.array(log.steps)))
    (cost_theirs, steps_theirs), (cost_ours, steps_ours) = runs
    assert len(cost_ours) == len(cost_theirs) >= 3
    np.testing.assert_array_equal(steps_ours, steps_theirs)
    np.testing.assert_allclose(cost_ours, cost_theirs, rtol=1e-8)


def test_the_dynamic_stage_solves_with_it(monkeypatch, problem):
    from planner_core.dynamic import solve

    dp, xs, us = problem
    made = []
    original = _riccati.SolverBoxFDDP
    monkeypatch.setattr(solve._riccati, "SolverBoxFDDP", lambda p: made.append(p) or original(p))
    outcome = solve.run_solver(dp, xs, us, replace(DynamicOptions(), max_iterations=1))
    assert made and outcome.iterations == 1
