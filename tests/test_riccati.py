"""The compiled backward pass (planner_core/dynamic/_riccati.cpp) against Crocoddyl's own, on the
contact problem of a short G1 step: the same gains and value functions up to rounding, infeasible
(with gaps) and feasible (BoxFDDP's box QP), for BoxFDDP and FDDP; its line search in pairs against
Crocoddyl's one step at a time; and the solve uses it."""

from __future__ import annotations

import time
from dataclasses import replace

import crocoddyl
import numpy as np
import pytest

from planner_core.dynamic import DynamicOptions
from planner_core.dynamic import _riccati
from planner_core.dynamic.initial import ik_configurations, ik_guess
from planner_core.dynamic.collision import pairs_at
from planner_core.dynamic.layout import make_layout
from planner_core.dynamic.problem import build, rebuild
from planner_core.dynamic.synthetic import step_sequence_toml, synthetic_plan
from planner_core.robot import load_robot
from planner_core.scene import load_scene

#: Relative agreement of gains and value functions: rounding (FMA, summation order) amplified by Quu's
#: conditioning; measured 3e-10 on G1's knee-knocker problem.
RTOL = 1e-7
#: The feed-forward k = -Quu⁻¹ Qu (box-projected) carries Qu's rounding (Qu sums gradients that
#: nearly cancel: 1e-8 relative) times Quu's conditioning: measured on the G1 step below 7.5e-8, and
#: 1.03e-7 once the lift-off cost joined the problem (at a node whose Quu has condition 1.7e6).
FEEDFORWARD_RTOL = 1e-6
#: Costs after several iterations whose arithmetic rounds differently (measured up to 2.3e-7: the
#: paired line search's rollouts at iteration 6, on a Xeon with AVX-512, where 1e-7 failed).
ITERATED_RTOL = 1e-6


def build_step(folder):
    """The layout, problem and IK guess (controls inside the torque box) of a short G1 step."""
    robot = load_robot("g1")
    scene = load_scene("knee_knocker")
    path = folder / "step.seq.toml"
    path.write_text(step_sequence_toml(robot, scene, step=-0.10, durations=(0.3, 0.4, 0.3, 0.4, 0.3)))
    kin = synthetic_plan(path, scene, robot)
    planning = robot.with_locked_joints(robot.dynamic_locked_joints)
    options = DynamicOptions().updated({"discretisation.dt": 0.05, "solver.method": "boxfddp"})
    layout = make_layout(kin, planning, scene, options, "boxfddp")
    configurations = ik_configurations(layout)
    dp = build(layout, pairs_at(layout, configurations))
    xs, us = ik_guess(dp, configurations)
    us = [np.clip(u, m.u_lb, m.u_ub) for u, m in zip(us, dp.problem.runningModels)]
    return layout, dp, xs, us


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    return build_step(tmp_path_factory.mktemp("riccati"))[1:]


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
        bound = FEEDFORWARD_RTOL if name == "k" else RTOL
        assert relative_difference(getattr(ours, name), getattr(theirs, name)) < bound, name


def test_a_few_iterations_follow_crocoddyl(problem):
    """Three iterations from the guess: the same step lengths and the same costs up to rounding (the
    rollouts are Crocoddyl's; the backward pass is compiled with FMA, which rounds otherwise, and the
    iterations amplify it: 1e-10 at the first cost, 1.8e-8 at the third on a Xeon with AVX-512 here;
    the step lengths, which a wrong gain or regularisation changes, must match exactly)."""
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
    np.testing.assert_allclose(cost_ours, cost_theirs, rtol=ITERATED_RTOL)


#: Step lengths that are the second of a pair (1/2, 1/8, ...): taken from the twin datas
SECOND_OF_A_PAIR = {0.5 ** k for k in range(1, 10, 2)}


def with_its_twin(solver, xs, us):
    """`solver` once its twin datas are made for the problem's models (a background thread makes them
    during solves: one-iteration solves until then)."""
    started = time.perf_counter()
    solver.solve(xs, us, 1, False, 1e-9)
    while not solver.twin_ready:
        assert time.perf_counter() - started < 60, "the twin datas were not made within 60 s"
        solver.solve(xs, us, 1, False, 1e-9)
    return solver


@pytest.mark.parametrize("kind", ["SolverBoxFDDP", "SolverFDDP"])
def test_the_line_search_in_pairs_takes_the_steps_of_crocoddyls(problem, kind):
    """With 2 threads the step lengths are tried two at a time; with 1, in turn, by Crocoddyl's own loop.
    Over iterations that take steps from both halves of a pair (a step from the second half leaves its
    datas in the problem, and the next iteration's derivatives are computed from them), the steps must
    be the same and the costs, gaps and states agree up to rounding (the paired rollouts are compiled
    with FMA). At the end, the problem's datas are its own again, computed at the solution."""
    dp, xs, us = problem
    threads = dp.problem.nthreads
    runs, paired = [], []
    try:
        for count in (1, 2):
            dp.problem.nthreads = count
            solver = getattr(_riccati, kind)(dp.problem)
            if count == 2:
                with_its_twin(solver, xs, us)
            datas = _riccati.data_addresses(dp.problem)
            log = crocoddyl.CallbackLogger()
            solver.setCallbacks([log])
            solver.solve(xs, us, 12, False, 1e-9)
            runs.append((np.array(log.costs), np.array(log.ffeass), np.array(log.steps), np.array(solver.xs)))
            paired.append(solver.paired_line_searches)
            assert _riccati.data_addresses(dp.problem) == datas
            costs = [d.cost for d in dp.problem.runningDatas]
            dp.problem.calc(solver.xs, solver.us)
            np.testing.assert_allclose(costs, [d.cost for d in dp.problem.runningDatas], rtol=1e-12)
    finally:
        dp.problem.nthreads = threads
    (costs_one, gaps_one, steps_one, xs_one), (costs_two, gaps_two, steps_two, xs_two) = runs
    assert len(steps_one) == 12
    assert paired == [0, 12]
    assert SECOND_OF_A_PAIR & set(steps_two) and set(steps_two) - SECOND_OF_A_PAIR
    np.testing.assert_array_equal(steps_two, steps_one)
    np.testing.assert_allclose(costs_two, costs_one, rtol=ITERATED_RTOL)
    np.testing.assert_allclose(gaps_two, gaps_one, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(xs_two, xs_one, rtol=0, atol=1e-6)


def test_a_kept_solver_remakes_its_twin_datas_for_rebuilt_nodes(tmp_path):
    """The solver is kept through the collision rounds (solve.solver_of). After a rebuild gives nodes
    other models (here without their collision pairs: residuals of another size), its twin datas for
    them must be remade: it then takes the steps of a new solver that tries them in turn."""
    from planner_core.dynamic import solve

    layout, dp, xs, us = build_step(tmp_path)
    solver = with_its_twin(solve.solver_of(dp), xs, us)
    rebuilt = [i for i, pairs in enumerate(dp.pairs_per_node) if pairs]
    assert len(rebuilt) >= 5
    dp = rebuild(layout, dp, [[] for _ in dp.pairs_per_node])
    assert solve.solver_of(dp) is solver
    with_its_twin(solver, xs, us)
    runs = []
    for kept in (True, False):
        dp.problem.nthreads = 2 if kept else 1
        current = solver if kept else _riccati.SolverBoxFDDP(dp.problem)
        log = crocoddyl.CallbackLogger()
        current.setCallbacks([log])
        current.solve(xs, us, 8, False, 1e-9)
        runs.append((np.array(log.steps), np.array(log.costs)))
    assert solver.paired_line_searches == 8
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_allclose(runs[0][1], runs[1][1], rtol=1e-7)


def test_the_dynamic_stage_solves_with_it(monkeypatch, problem):
    from planner_core.dynamic import solve

    dp, xs, us = problem
    made = []
    original = _riccati.SolverBoxFDDP
    monkeypatch.setattr(solve._riccati, "SolverBoxFDDP", lambda p: made.append(p) or original(p))
    outcome = solve.run_solver(dp, xs, us, replace(DynamicOptions().solver, max_iterations=1))
    assert made and outcome.iterations == 1


def test_the_twin_releases_replaced_models_on_the_calling_thread():
    """Regression (the suite's rare SIGSEGV): a model that ShootingProblem.updateModel replaced was last
    held by the twin's bookkeeping, and the background thread that remakes the twin datas released it,
    freeing Python objects without the GIL while the main thread ran Python. Replaced models must die
    on the thread that called solve (the one holding the GIL)."""
    import threading
    import weakref

    horizon = 12
    models = [crocoddyl.ActionModelLQR(4, 2) for _ in range(horizon)]
    problem = crocoddyl.ShootingProblem(np.zeros(4), models, crocoddyl.ActionModelLQR(4, 2))
    problem.nthreads = 2
    solver = with_its_twin(_riccati.SolverFDDP(problem), [], [])
    died = []
    finalizers = [weakref.finalize(m, lambda: died.append(threading.get_ident())) for m in models]
    for t in range(horizon):
        problem.updateModel(t, crocoddyl.ActionModelLQR(4, 2))
    del models
    assert not died   # the twin still holds them
    with_its_twin(solver, [], [])
    assert len(died) == horizon and not any(f.alive for f in finalizers)
    assert set(died) == {threading.get_ident()}
