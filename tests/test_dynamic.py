"""Dynamic stage: a short G1 stepping problem solved end to end, its report, the independent
verification (and that the verification can fail), JSON round trip, progress, cancellation and the
time limit. Long crossings are in bench/dynamic.py. Budget: <= 60 s on the 2-core machine."""

from __future__ import annotations

import json
import threading
from dataclasses import replace

import numpy as np
import pytest

from planner_core.dynamic import DynamicOptions, DynamicPlan, DynamicStatus, DynamicWeights, plan_dynamic
from planner_core.dynamic.layout import surface_rotation
from planner_core.dynamic.nodes import build_nodes
from planner_core.dynamic.synthetic import step_sequence_toml, synthetic_plan
from planner_core.errors import SpecError
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.verify_dynamic import verify_dynamic

#: A 0.1 m backward step (the knee-knocker's sill is ahead), 3.2 s, 0.05 s knots: 64 knots + 2 impulses.
DURATIONS = (0.6, 0.7, 0.6, 0.7, 0.6)
OPTIONS = DynamicOptions().updated({"discretisation.dt": 0.05, "solver.max_iterations": 120, "solver.time_limit_s": 40.0})


#: The joints the solve holds still: G1's wrists, on this step with no hand contact.
HELD = tuple(f"{side}_wrist_{axis}_joint" for side in ("left", "right") for axis in ("roll", "pitch", "yaw"))


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    robot = load_robot("g1")
    scene = load_scene("knee_knocker")
    path = tmp_path_factory.mktemp("dyn") / "step.seq.toml"
    path.write_text(step_sequence_toml(robot, scene, step=-0.10, durations=DURATIONS))
    return robot, scene, synthetic_plan(path, scene, robot)


@pytest.fixture(scope="module")
def solved(setup):
    robot, scene, kin = setup
    history = []
    options = OPTIONS.updated({"model.locked_joints": HELD})   # the wrists held: a hand touching nothing needs none
    plan = plan_dynamic(kin, robot, scene, options, progress=lambda i, c, g: history.append((i, c, g)))
    return plan, history


def test_nodes_follow_the_sequence(setup):
    _, _, kin = setup
    nodes = build_nodes(kin, OPTIONS)
    kinds = [n.kind for n in nodes]
    assert kinds.count("terminal") == 1 and kinds[-1] == "terminal"
    # a foot lands at the start of segments 2 and 4: one impulse each, holding both feet
    impulses = [n for n in nodes if n.kind == "impulse"]
    assert [n.segment for n in impulses] == [2, 4]
    assert all(set(n.contacts) == {"LF", "RF"} for n in impulses)
    running = [n for n in nodes if n.kind == "running"]
    assert sum(n.dt for n in running) == pytest.approx(sum(DURATIONS), abs=1e-9)
    assert all(set(n.contacts) == {"RF"} for n in running if n.segment == 1)


def test_terminal_node_has_no_force_barriers(setup):
    """Crocoddyl's state-only terminal calc solves no contact forces: they stay zero whatever the
    state, so a friction or CoP barrier there would only add a constant. The terminal node keeps its
    contacts at rest instead."""
    from planner_core.dynamic.problem import build_problem

    robot, scene, kin = setup
    dp = build_problem(kin, robot, scene, OPTIONS)
    terminal, data = dp.problem.terminalModel, dp.problem.terminalData
    names = set(terminal.differential.costs.costs["stack"].cost.names)
    assert {"contact_velocity_LF", "contact_velocity_RF"} <= names
    assert not {n for n in names if n.startswith(("friction", "cop"))}
    x = dp.x0.copy()
    x[dp.model.nq:] = np.random.default_rng(3).standard_normal(dp.model.nv)
    terminal.calc(data, x)
    forces = data.differential.multibody.contacts.contacts.todict()
    assert all(np.allclose(forces[f"contact_{foot}"].f.vector, 0.0) for foot in ("LF", "RF"))


def test_a_lifted_contact_is_at_rest_at_its_lift_off_knot(setup):
    """The first knot after a contact ends carries that contact point's velocity cost (the last
    contact step holds it to first order only), and no other knot does."""
    from planner_core.dynamic.problem import build_problem

    robot, scene, kin = setup
    dp = build_problem(kin, robot, scene, OPTIONS)
    times, contacts = kin.sequence.times, kin.planned.contacts
    expected, found = set(), set()
    for node, model in zip(dp.nodes, dp.problem.runningModels):
        if node.kind != "running":
            continue
        names = set(model.differential.costs.costs["stack"].cost.names)
        found |= {(node.t, n.rsplit("_", 1)[1]) for n in names if n.startswith("lift_off_velocity_")}
        if node.segment > 0 and abs(node.t - times[node.segment]) < 1e-9:
            expected |= {(node.t, f) for f in contacts[node.segment - 1] if f not in node.contacts}
    assert expected and found == expected      # the synthetic step lifts a foot in segments 1 and 3


def test_thread_count_reaches_the_problem(setup):
    """DynamicOptions.threads is Crocoddyl's node-loop thread count, 1 included (its default is one
    per core)."""
    from planner_core.dynamic.problem import build_problem

    robot, scene, kin = setup
    for threads in (1, 2):
        assert build_problem(kin, robot, scene, OPTIONS.updated({"solver.threads": threads})).problem.nthreads == threads


def test_hand_cone_axis_follows_the_surface_normal():
    R = surface_rotation(np.array([0.0, -1.0, 0.0]))          # left jamb's inner face
    assert np.allclose(R[:, 2], [0.0, -1.0, 0.0])
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    assert abs(R[:, 0] @ np.array([1.0, 0.0, 0.0])) == pytest.approx(1.0)   # tangent x = walking direction


def test_solve_meets_the_bars(setup, solved):
    robot, _, kin = setup
    plan, _ = solved
    report = plan.report
    assert report.status == "converged" and report.converged
    assert 0 < report.warmup_iterations < report.iterations
    # solver "auto": BoxFDDP converged, so FDDP was never tried
    assert report.solver == "boxfddp" and set(report.guesses) == {"ik/boxfddp"}
    assert report.gap < 1e-6
    assert report.max_torque_ratio <= 1.0 + 1e-9
    assert report.max_friction_violation <= 1e-3
    assert report.max_cop_violation_m <= 1e-3
    assert report.max_joint_limit_violation_rad <= 1e-3
    assert report.max_contact_speed <= 0.01
    assert report.max_target_error <= 0.03
    assert report.min_clearance_m >= -0.01
    assert report.ends_on_both_feet
    # every knot time is distinct and increasing; forces are zero off contact
    assert np.all(np.diff(plan.t) > 0)
    lifted = (plan.t > 0.6 + 1e-9) & (plan.t < 1.3 - 1e-9)
    assert np.all(plan.forces["LF"][lifted] == 0.0) and np.all(plan.forces["RF"][lifted][:, 2] > 0.0)
    # the weight is carried: mean vertical contact force ≈ m g
    total_fz = sum(plan.forces[f][:, 2] for f in ("LF", "RF"))
    assert np.mean(total_fz) == pytest.approx(robot.mass * 9.81, rel=0.05)


def test_locked_joints_are_back_in_the_plan_at_rest_with_their_holding_torques(setup, solved):
    """The solve held G1's wrists; the plan is on the full model: the wrists at their standing value
    and at rest, their torques those that hold the hands still, checked independently below."""
    import pinocchio as pin

    robot, _, _ = setup
    plan, _ = solved
    assert plan.joint_names == robot.joint_names and plan.q.shape[1] == robot.model.nq
    assert plan.tau.shape[1] == len(robot.joint_names) == len(plan.armature)
    locked = [robot.joint_names.index(j) for j in HELD]
    assert np.all(plan.q[:, 7 + np.array(locked)] == robot.q0[7 + np.array(locked)])
    assert np.all(plan.v[:, 6 + np.array(locked)] == 0.0)
    # a free hand (no contact here) hangs from its wrist: at the stillest knot its holding torque is
    # the gravity torque of the links beyond the wrist (Pinocchio's, on the full model)
    a = np.diff(plan.v, axis=0) / np.diff(plan.t)[:, None]
    still = int(np.argmin(np.abs(plan.v[:-1]).max(axis=1) + np.abs(a).max(axis=1)))
    gravity = pin.computeGeneralizedGravity(robot.model, robot.create_data(), plan.q[still])[6:]
    assert np.allclose(plan.tau[still, locked], gravity[locked], atol=0.02)
    assert np.abs(gravity[locked]).max() > 0.05                 # not trivially zero


def test_progress_reports_every_iteration(solved):
    plan, history = solved
    assert [h[0] for h in history] == list(range(1, len(history) + 1))
    assert len(history) == plan.report.iterations
    assert all(np.isfinite(c) and g >= 0.0 for _, c, g in history)


def test_independent_verification_passes(setup, solved):
    robot, scene, _ = setup
    plan, _ = solved
    report = verify_dynamic(plan, robot, scene)
    failed = [(c.name, c.value, c.tolerance) for c in report.failed]
    assert report.passed, failed
    assert report.check("rnea_torque").value < 1e-6       # same dynamics to rounding
    assert report.check("rnea_base").value < 1e-6
    # one source: the report's figures are the verification's (motion_metrics); the clearance is taken
    # on the problem's robot (wrists held where the plan has them), the same geometry
    r = plan.report
    assert r.min_clearance_m == pytest.approx(report.check("clearance").value, abs=1e-9)
    for name, value in (("friction", r.max_friction_violation), ("centre_of_pressure", r.max_cop_violation_m),
                        ("no_slip", r.max_contact_speed), ("torque_limits", r.max_torque_ratio),
                        ("joint_limits", r.max_joint_limit_violation_rad), ("impulse_velocity_jump", r.max_impulse_velocity_jump),
                        ("ends_past_obstacles", float(r.ends_past_obstacles)), ("ends_on_both_feet", float(r.ends_on_both_feet))):
        assert value == report.check(name).value, name


def test_min_clearance_is_the_minimum_over_every_pair(setup, solved):
    """The pruned search (bounding spheres against obstacle boxes) finds what coal finds on every pair,
    also with the robot pushed into the sill."""
    import coal
    import pinocchio as pin

    from planner_core.collision_shapes import obstacle_shapes, robot_shapes
    from planner_core.motion_metrics import min_clearance

    robot, scene, _ = setup
    plan, _ = solved
    model, shapes, obstacles = robot.model, robot_shapes(robot), obstacle_shapes(scene)
    data, request, result = model.createData(), coal.DistanceRequest(), coal.DistanceResult()
    sill = next(o for o in scene.obstacles if o.name == "sill")
    for shift in (0.0, float(sill.vertices[:, 0].mean() - plan.q[0][0])):       # standing; the base over the sill
        q = plan.q[:3].copy()
        q[:, 0] += shift
        t = np.arange(3) * 1e-3                                                 # no configurations between the knots
        brute = np.inf
        for configuration in q:
            pin.forwardKinematics(model, data, configuration)
            for s in shapes:
                M = data.oMi[s.joint] * s.placement
                for _, obstacle in obstacles:
                    result.clear()
                    brute = min(brute, coal.distance(s.shape, coal.Transform3s(M.rotation, M.translation), obstacle,
                                                     coal.Transform3s(), request, result))
        assert min_clearance(model, shapes, obstacles, t, q).distance == pytest.approx(brute, abs=1e-12)
    assert brute < -0.05                                                        # the second case penetrates


def test_verification_detects_tampering(setup, solved):
    robot, scene, _ = setup
    plan, _ = solved
    data = plan.to_json_dict()
    tau = np.array(data["tau"])
    tau[10, 3] += 1.0                                       # 1 N·m on one knee at one knot
    data["tau"] = tau.tolist()
    assert not verify_dynamic(data, robot, scene).check("rnea_torque").passed
    data = plan.to_json_dict()
    forces = np.array(data["forces"]["RF"])
    k = 5                                                   # t = 0.25 s, both feet down
    forces[k, 0] += 0.9 * forces[k, 2]                      # tangential force beyond mu = 0.6
    data["forces"]["RF"] = forces.tolist()
    report = verify_dynamic(data, robot, scene)
    assert not report.check("friction").passed and not report.check("rnea_base").passed
    data = plan.to_json_dict()
    q = np.array(data["q"])
    q[:, 0] += 0.30                                         # shift the whole motion into the sill
    data["q"] = q.tolist()
    assert not verify_dynamic(data, robot, scene).check("clearance").passed


def test_a_sole_below_the_force_floor_is_unloaded_not_a_cop_figure(setup, solved):
    """Below motion_metrics.COP_MIN_FORCE a sole's CoP (moment / f_n) is undefined: the CoP check leaves
    that knot out and unloaded_soles reports it; the same moment on a loaded sole is a CoP figure."""
    from planner_core.motion_metrics import COP_MIN_FORCE

    robot, scene, _ = setup
    plan, _ = solved
    k = 5                                                   # t = 0.25 s, both feet down
    assert verify_dynamic(plan, robot, scene).check("unloaded_soles").value == 0
    for normal, unloaded in ((0.5 * COP_MIN_FORCE, True), (3.0 * COP_MIN_FORCE, False)):
        data = plan.to_json_dict()
        forces = np.array(data["forces"]["RF"])
        forces[k] = [0.0, 0.0, normal, 0.0, 2.0, 0.0]      # 2 N·m about y: the CoP 0.2-1.3 m behind the sole centre
        data["forces"]["RF"] = forces.tolist()
        report = verify_dynamic(data, robot, scene)
        cop, floor = report.check("centre_of_pressure"), report.check("unloaded_soles")
        assert floor.information and floor.passed
        if unloaded:
            assert floor.value == 1 and f"RF at t={plan.t[k]:.2f} s ({normal:.1f} N" in floor.detail
            assert cop.passed, cop.value
        else:
            assert floor.value == 0 and not cop.passed
            assert cop.value > 0.05                         # 2 N·m / 9 N = 0.22 m against a 0.1 m half length


def test_verification_detects_drift_and_tilted_soles(setup, solved):
    import pinocchio as pin

    robot, scene, _ = setup
    plan, _ = solved
    data = plan.to_json_dict()
    q, t = np.array(data["q"]), np.array(data["t"])
    q[:, 0] += 0.03 * t / t[-1]            # the whole robot creeps 3 cm, at 0.9 cm/s: under the slip bar
    data["q"] = q.tolist()
    report = verify_dynamic(data, robot, scene)
    assert report.check("no_slip").passed               # the speeds in v are untouched
    assert not report.check("contact_drift").passed
    assert report.check("contact_drift").value == pytest.approx(0.03 * 1.9 / t[-1], rel=0.05)  # longest spans: 1.9 s
    assert report.check("sole_tilt").passed and report.check("sole_height").passed
    data = plan.to_json_dict()
    q = np.array(data["q"])
    pitch = pin.Quaternion(pin.utils.rpyToMatrix(0.0, 0.1, 0.0))
    for k in range(len(q)):                              # the whole motion pitched 0.1 rad about the base
        base = pin.Quaternion(q[k, 6], *q[k, 3:6])
        q[k, 3:7] = (base * pitch).coeffs()
    data["q"] = q.tolist()
    report = verify_dynamic(data, robot, scene)
    assert report.check("sole_tilt").value == pytest.approx(0.1, abs=0.01) and not report.check("sole_tilt").passed
    data = plan.to_json_dict()
    q = np.array(data["q"])
    q[:, 2] -= 0.02                                      # the whole motion 2 cm into the floor
    data["q"] = q.tolist()
    report = verify_dynamic(data, robot, scene)
    assert report.check("sole_height").value == pytest.approx(0.02, abs=0.003) and not report.check("sole_height").passed
    assert report.check("contact_drift").passed and report.check("sole_tilt").passed


def test_json_round_trip(solved):
    plan, _ = solved
    text = json.dumps(plan.to_json_dict())
    back = DynamicPlan.from_json_dict(json.loads(text))
    assert np.array_equal(back.q, plan.q) and np.array_equal(back.tau, plan.tau)
    assert back.status is DynamicStatus.CONVERGED and json.loads(text)["report"]["status"] == "converged"
    assert back.contacts == plan.contacts
    assert all(np.array_equal(back.forces[f], plan.forces[f]) for f in plan.forces)
    assert back.report == plan.report
    assert back.to_json_dict() == json.loads(text)
    assert set(plan.to_json_dict()["forces"]) == {"LF", "RF", "LH", "RH"}
    assert np.asarray(plan.to_json_dict()["forces"]["LH"]).shape[1] == 3
    older = json.loads(text)                 # plan files written before the report named its solver
    del older["report"]["solver"]
    assert DynamicPlan.from_json_dict(older).report.solver == "boxfddp"


def test_cancel_returns_the_last_iterate(setup):
    robot, scene, kin = setup
    event = threading.Event()
    seen = []

    def progress(i, c, g):
        seen.append(i)
        if i >= 2:
            event.set()

    plan = plan_dynamic(kin, robot, scene, OPTIONS.updated({"solver.max_iterations": 50}), progress=progress, cancel=event)
    assert plan.status == "cancelled" and not plan.report.converged
    assert seen == [1, 2] and plan.report.iterations == 2
    assert np.all(np.isfinite(plan.q))
    before = plan_dynamic(kin, robot, scene, OPTIONS, cancel=lambda: True)
    assert before.status == "cancelled" and before.report.iterations == 0


def test_time_limit(setup):
    robot, scene, kin = setup
    plan = plan_dynamic(kin, robot, scene, OPTIONS.updated({"solver.time_limit_s": 1e-3}))
    assert plan.status == "time_limit" and plan.report.iterations == 1


def test_relative_stop_ends_at_a_feasible_iterate(setup, solved):
    """With the relative test off, FDDP runs to its absolute threshold; with it on (the default) it
    stops earlier, at a feasible iterate whose cost is within 1 % of the longer solve's."""
    robot, scene, kin = setup
    plan, history = solved
    strict = plan_dynamic(kin, robot, scene, OPTIONS.updated({"solver.relative_stop": 0.0}))
    assert plan.report.iterations < strict.report.iterations          # 34 against 43 here
    assert history[-1][2] <= 1e-9
    assert plan.report.cost <= 1.01 * strict.report.cost
    with pytest.raises(SpecError, match="solver.relative_stop"):
        DynamicOptions().updated({"solver.relative_stop": -1.0})


def test_warmup_scales_only_the_contact_barriers_and_restores_them(setup):
    """The warm-up solves with the friction, CoP and contact-velocity weights scaled, then the full
    problem goes on from its iterate: the weights are the built ones afterwards, the iterations add up,
    and the cost reported is the full problem's, also when the budget ends inside the warm-up."""
    from planner_core.dynamic import solve_with_pair_refinement
    from planner_core.dynamic.initial import ik_configurations, ik_guess
    from planner_core.dynamic.costs import cost_weight
    from planner_core.dynamic.layout import make_layout
    from planner_core.dynamic.problem import build

    robot, scene, kin = setup
    options = OPTIONS.updated({"collision.rounds": 0})
    layout = make_layout(kin, robot, scene, options, "boxfddp")
    dp = build(layout, [[] for _ in layout.nodes])
    xs0, us0 = ik_guess(dp, ik_configurations(layout))
    names = {name.rsplit("_", 1)[0] for _, name, _ in dp.contact_costs}
    assert names == {"friction", "cop", "contact_velocity", "lift_off_velocity"}
    built = [cost_weight(owner, name) for owner, name, _ in dp.contact_costs]

    def solve(**changes):
        return solve_with_pair_refinement(layout, lambda: (dp, xs0, us0), options.updated({"solver": changes}), None, None,
                                          float("inf"), 0)[1]

    outcome = solve()
    assert [cost_weight(owner, name) for owner, name, _ in dp.contact_costs] == built
    assert outcome.status == "converged" and outcome.iterations == len(outcome.history)
    assert 0 < outcome.warmup < outcome.iterations
    assert outcome.cost == pytest.approx(dp.problem.calc(outcome.xs, outcome.us), rel=1e-9)
    stopped = solve(max_iterations=2)                                  # ends inside the warm-up
    assert stopped.status == "max_iterations" and stopped.iterations == stopped.warmup == 2
    assert stopped.cost == pytest.approx(dp.problem.calc(stopped.xs, stopped.us), rel=1e-9)
    assert outcome.iterations < solve(warmup_scale=1.0).iterations      # 30 against 49 here
    with pytest.raises(SpecError, match="solver.warmup_scale"):
        DynamicOptions().updated({"solver.warmup_scale": 0.0})


def test_plateau_stops_where_the_cost_no_longer_falls():
    """The relative stop at a feasible iterate: the expected improvement, or the cost's fall over the
    last `window` iterations from a feasible iterate, below relative_stop × cost."""
    from planner_core.dynamic.solve import _Monitor

    monitor = _Monitor(None, None, float("inf"), relative_stop=1e-3, window=3)
    monitor.history = [(1, 1010.0, 0.0), (2, 1005.0, 0.0), (3, 1002.0, 0.0), (4, 1000.5, 0.0)]
    assert not monitor._stationary(expected=10.0)          # fell 9.5 over 3 iterations: above 1.0005
    assert monitor._stationary(expected=0.5)               # expected improvement below 1e-3 × cost
    monitor.history[-1] = (4, 1009.5, 0.0)
    assert monitor._stationary(expected=10.0)              # fell 0.5 over 3 iterations
    monitor.history[0] = (1, 1010.0, 1e-3)
    assert not monitor._stationary(expected=10.0)          # the window starts at an infeasible iterate
    off = _Monitor(None, None, float("inf"), relative_stop=1e-3, window=0)
    off.history = [(1, 1010.0, 0.0), (2, 1009.8, 0.0), (3, 1009.7, 0.0), (4, 1009.6, 0.0)]
    assert not off._stationary(expected=10.0)              # window 0: only the expected improvement counts
    with pytest.raises(SpecError, match="solver.plateau_window"):
        DynamicOptions().updated({"solver.plateau_window": -1})


def test_largest_step_drops_only_the_longer_steps(setup):
    """solver.largest_step cuts the line search's list from above: the accepted steps stay below it,
    and where the full list never accepted a longer step, the iterates are the same."""
    from planner_core.dynamic.initial import ik_configurations, ik_guess
    from planner_core.dynamic.layout import make_layout
    from planner_core.dynamic.problem import build
    from planner_core.dynamic.solve import run_solver, solver_of, step_lengths

    assert step_lengths(1.0) == [2.0 ** -i for i in range(10)] and step_lengths(0.3) == step_lengths(0.25)
    robot, scene, kin = setup
    layout = make_layout(kin, robot, scene, OPTIONS, "boxfddp")
    dp = build(layout, [[] for _ in layout.nodes])
    xs0, us0 = ik_guess(dp, ik_configurations(layout))

    def solve(largest):
        steps = []
        options = replace(OPTIONS.solver, max_iterations=4, relative_stop=0.0, largest_step=largest)
        outcome = run_solver(dp, xs0, us0, options, progress=lambda *_: steps.append(solver_of(dp).stepLength))
        assert list(solver_of(dp).alphas) == step_lengths(largest)
        return outcome, steps

    full, steps = solve(1.0)
    longest = max(steps)
    assert longest < 1.0              # 0.25, then 0.5 three times here: the cut list differs from the full one
    cut, cut_steps = solve(longest)
    assert cut_steps == steps and [h[1] for h in cut.history] == pytest.approx([h[1] for h in full.history], rel=1e-9)
    shorter, shorter_steps = solve(longest / 2)
    assert max(shorter_steps) <= longest / 2
    with pytest.raises(SpecError, match="solver.largest_step"):
        DynamicOptions().updated({"solver.largest_step": 0.0})


def test_pair_refinement_adds_the_pairs_near_the_solution(setup):
    """Started with no collision pairs at all, the refinement re-chooses them at the warm-up's iterate
    and continues: the final problem has a barrier on every pair within the activation distance there."""
    from planner_core.dynamic import solve_with_pair_refinement
    from planner_core.dynamic.initial import ik_configurations, ik_guess
    from planner_core.dynamic.collision import pairs_at
    from planner_core.dynamic.layout import make_layout
    from planner_core.dynamic.problem import build
    from planner_core.dynamic.solve import run_warmup

    robot, scene, kin = setup
    options = OPTIONS.updated({"collision.rounds": 1, "collision.margin": 0.1})   # every near pair counts as violated
    layout = make_layout(kin, robot, scene, options, "boxfddp")
    configurations = ik_configurations(layout)
    dp = build(layout, [[] for _ in layout.nodes])
    xs0, us0 = ik_guess(dp, configurations)
    first = run_warmup(dp, xs0, us0, options.solver)        # the refinement's first solve, deterministic
    final, outcome = solve_with_pair_refinement(layout, lambda: (dp, xs0, us0), options, None, None, float("inf"), 0)
    expected = pairs_at(layout, [x[: dp.model.nq] for x in first.xs])
    assert dp.collision_pairs == 0 and sum(map(len, expected)) > 0
    assert all(set(e) <= set(f) for e, f in zip(expected, final.pairs_per_node))
    assert final.collision_pairs == sum(map(len, final.pairs_per_node))
    assert outcome.iterations == len(outcome.history) > first.iterations
    assert outcome.iterations <= options.solver.max_iterations
    assert np.all([np.all(np.isfinite(x)) for x in outcome.xs])
    # the nodes rebuilt in place are those a whole build makes: the same cost at every node
    fresh = build(layout, final.pairs_per_node)
    assert final.problem is dp.problem and fresh.collision_pairs == final.collision_pairs
    assert len(fresh.contact_costs) == len(final.contact_costs)
    costs = []
    for candidate in (final, fresh):
        candidate.problem.calc(outcome.xs, outcome.us)
        costs.append([d.cost for d in candidate.problem.runningDatas])
    assert costs[0] == costs[1]


def test_auto_falls_back_to_fddp_where_boxfddp_stalls(setup, monkeypatch):
    import planner_core.dynamic as stage

    real = stage.solve_with_pair_refinement

    def boxfddp_stalls(layout, start, options, *args):
        if layout.method != "boxfddp":
            return real(layout, start, options, *args)
        dp, outcome = real(layout, start, options.updated({"solver.max_iterations": 1}), *args)
        return dp, replace(outcome, status="stalled")

    monkeypatch.setattr(stage, "solve_with_pair_refinement", boxfddp_stalls)
    robot, scene, kin = setup
    plan = plan_dynamic(kin, robot, scene, OPTIONS.updated({"solver.max_iterations": 10}))
    assert plan.report.solver == "fddp"
    assert set(plan.report.guesses) == {"ik/boxfddp", "ik/fddp"}
    assert plan.report.guesses["ik/boxfddp"]["status"] == "stalled"


def test_unstable_contact_gains_are_refused(setup):
    """The Baumgarte stability test agrees with the spectral radius of the discretised contact error
    dynamics, and a plan whose knots are too far apart for the gains is refused before any solve."""
    from planner_core.dynamic.nodes import check_contact_gains

    rng = np.random.default_rng(3)
    decided = 0
    for kd, kp, dt in zip(rng.uniform(0, 80, 400), rng.uniform(0, 800, 400), rng.uniform(0.01, 0.12, 400)):
        step = np.array([[1 - kp * dt**2, dt * (1 - kd * dt)], [-kp * dt, 1 - kd * dt]])
        radius = max(abs(np.linalg.eigvals(step)))
        if abs(radius - 1.0) < 1e-3:
            continue                                          # too close to the boundary to call
        options = OPTIONS.updated({"contacts.damping": float(kd), "contacts.stiffness": float(kp)})
        try:
            check_contact_gains(options, float(dt), 0)
            stable = True
        except SpecError:
            stable = False
        assert stable == (radius < 1.0), (kd, kp, dt, radius)
        decided += 1
    assert decided > 350
    robot, scene, kin = setup
    with pytest.raises(SpecError) as error:
        plan_dynamic(kin, robot, scene, OPTIONS.updated({"discretisation.dt": 0.15}))           # kd·dt about 2.8 (kd 20 /s)
    assert error.value.field == "contacts.damping" and "segment 1" in str(error.value)
    with pytest.raises(SpecError) as error:
        build_nodes(kin, OPTIONS.updated({"contacts.stiffness": 900.0}))         # kp·dt² = 2.25 >= 4 - 2
    assert error.value.field == "contacts.stiffness"
    assert build_nodes(kin, OPTIONS.updated({"discretisation.dt": 0.11, "contacts.damping": 15.0, "contacts.stiffness": 30.0}))


def test_bad_options_name_the_field():
    with pytest.raises(SpecError, match="solver.initial_guess"):
        DynamicOptions().updated({"solver.initial_guess": "zero"})
    with pytest.raises(SpecError, match="discretisation.knots"):
        DynamicOptions().updated({"discretisation.knots": [10, 1]})
    with pytest.raises(SpecError, match="collision.activation"):
        DynamicOptions().updated({"collision": {"margin": 0.05, "activation": 0.04}})
    with pytest.raises(SpecError) as error:
        DynamicWeights(cop=-1.0)
    assert error.value.field == "cop"
    options = DynamicOptions().updated({"discretisation.knots": [5, 6], "contacts.friction": {"ground": 0.8}})
    assert DynamicOptions.from_dict(json.loads(json.dumps(options.to_dict()))) == options
    assert options.contacts.mu("ground") == 0.8 and options.contacts.mu("sill_top") == options.contacts.default_friction


def test_robot_profile_weights_reach_the_options(tmp_path):
    from planner_core.robot.model_files import robots_dir

    text = (robots_dir() / "g1.toml").read_text().split("\n[dynamic_weights]")[0]   # any weights of the profile dropped
    path = tmp_path / "g1.toml"
    path.write_text(text + "\n[dynamic_weights]\ncontact_velocity = 2e6\n")
    options = DynamicOptions.for_robot(load_robot(path), {"solver.max_iterations": 7})
    assert options.weights.contact_velocity == 2e6 and options.solver.max_iterations == 7
    assert options.weights.cop == DynamicOptions().weights.cop          # the rest keep their defaults
    path.write_text(text + "\n[dynamic_weights]\ncontact_velocty = 2e6\n")
    with pytest.raises(SpecError) as error:
        DynamicOptions.for_robot(load_robot(path))
    assert error.value.field == "dynamic_weights.contact_velocty" and str(path) in str(error.value)
    path.write_text(text + "\n[dynamic_weights]\ncop = -1.0\n")
    with pytest.raises(SpecError) as error:
        load_robot(path)
    assert error.value.field == "dynamic_weights.cop"


def test_robot_profile_options_reach_the_options(tmp_path):
    """`[dynamic_options]`: the robot's own defaults of DynamicOptions fields; bad names and values are
    SpecErrors naming the profile's field."""
    from planner_core.robot.model_files import robots_dir

    text = (robots_dir() / "g1.toml").read_text()
    path = tmp_path / "g1.toml"
    path.write_text(text + "\n[dynamic_options]\ncollision.margin = 0.03\ndiscretisation.dt = 0.05\n")
    robot = load_robot(path)
    options = DynamicOptions.for_robot(robot, {"discretisation.dt": 0.045})
    assert options.collision.margin == 0.03 and options.discretisation.dt == 0.045      # the call's changes win
    assert options.model.locked_joints == robot.dynamic_locked_joints
    assert robot.source_digest == load_robot("g1").source_digest                   # the reach cache stays valid
    for table, field in (("weights.cop = 1", "dynamic_options"), ("collision.mragin = 0.03", "dynamic_options.collision.mragin"),
                         ("dt = 0.04", "dynamic_options.dt"), ("discretisation.dt = -0.04", "dynamic_options.discretisation.dt"),
                         ('discretisation.dt = "fast"', "dynamic_options.discretisation.dt")):
        path.write_text(text + f"\n[dynamic_options]\n{table}\n")
        with pytest.raises(SpecError) as error:
            DynamicOptions.for_robot(load_robot(path))
        assert error.value.field == field and str(path) in str(error.value)


@pytest.mark.parametrize("lookback", [0.0, 0.03])
def test_distance_residual_matches_coal_and_finite_differences(lookback):
    """The compiled coal-distance residual, used as Crocoddyl uses it (inside a CostModelResidual),
    against coal.distance called directly from Python, and its Jacobian against central differences.
    With a lookback h (s), at the configuration q ⊕ (-h v), where the robot was h before the knot."""
    import coal
    import crocoddyl
    import pinocchio as pin

    from planner_core.collision_shapes import obstacle_shapes, robot_shapes
    from planner_core.dynamic.collision import distance_residual
    from planner_core.dynamic.layout import model_with_soles

    robot = load_robot("g1")
    scene = load_scene("knee_knocker")
    model, _ = model_with_soles(robot)
    state = crocoddyl.StateMultibody(model)
    nu = model.nv - 6
    shapes = [s for s in robot_shapes(robot) if s.name.startswith(("left_knee_link", "left_ankle_roll_link_0", "torso_link"))]
    obstacles = obstacle_shapes(scene)
    sill = [i for i, (name, _) in enumerate(obstacles) if name == "sill"][0]
    pairs = [(i, sill) for i in range(len(shapes))]
    cost = crocoddyl.CostModelResidual(state, distance_residual(state, nu, shapes, obstacles, pairs, lookback=lookback))
    rng = np.random.default_rng(3)
    q = robot.q0.copy()
    q[7:] += rng.uniform(-0.2, 0.2, size=model.nv - 6)
    q[0] += 0.02
    v = rng.uniform(-1.0, 1.0, size=model.nv)          # rad/s, m/s: the base moves and turns too
    x = np.concatenate([q, v])

    def evaluate(xx, diff=False):
        pdata = model.createData()
        pin.computeAllTerms(model, pdata, xx[: model.nq], xx[model.nq:])
        data = cost.createData(crocoddyl.DataCollectorMultibody(pdata))
        cost.calc(data, xx, np.zeros(nu))
        if diff:
            cost.calcDiff(data, xx, np.zeros(nu))
            return np.array(data.residual.r), np.atleast_2d(np.array(data.residual.Rx)), pdata
        return np.array(data.residual.r)

    r, Rx, _ = evaluate(x, diff=True)
    assert np.all(r > 0.0) and np.all(r < 0.6)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    kinematics = model.createData()
    pin.forwardKinematics(model, kinematics, pin.integrate(model, q, -lookback * v))
    for value, shape in zip(r, shapes):
        placement = kinematics.oMi[shape.joint] * shape.placement
        expected = coal.distance(shape.shape, coal.Transform3s(placement.rotation, placement.translation),
                                 obstacles[sill][1], coal.Transform3s(), request, result)
        assert abs(value - expected) < 1e-12
    eps = 1e-6
    numeric = np.zeros_like(Rx)
    for i in range(state.ndx):
        dx = np.zeros(state.ndx)
        dx[i] = eps
        numeric[:, i] = (evaluate(state.integrate(x, dx)) - evaluate(state.integrate(x, -dx))) / (2 * eps)
    assert np.allclose(Rx, numeric, atol=1e-5), np.abs(Rx - numeric).max()
    if lookback:
        assert np.abs(Rx[:, model.nv:]).max() > 1e-3      # the velocity part is really there
    else:
        assert not Rx[:, model.nv:].any()


def test_bounded_distance_residual_gives_the_exact_barrier():
    """With exact_below, pairs surely farther skip coal: their value is a lower bound above exact_below
    and their Jacobian row is zero, so a barrier acting below exact_below gets the same cost, gradient
    and Hessian as from exact distances (every shape against every obstacle, at random poses)."""
    import crocoddyl
    import pinocchio as pin

    from planner_core.collision_shapes import obstacle_shapes, robot_shapes
    from planner_core.dynamic.collision import distance_residual
    from planner_core.dynamic.layout import model_with_soles

    robot, scene = load_robot("g1"), load_scene("knee_knocker")
    model, _ = model_with_soles(robot)
    state = crocoddyl.StateMultibody(model)
    nu = model.nv - 6
    shapes, obstacles = robot_shapes(robot), obstacle_shapes(scene)
    pairs = [(i, j) for i in range(len(shapes)) for j in range(len(obstacles))]
    margin = 0.02
    barrier = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(np.full(len(pairs), margin),
                                                                                   np.full(len(pairs), 1e10)))
    costs = {bound: crocoddyl.CostModelResidual(state, barrier, distance_residual(state, nu, shapes, obstacles, pairs, bound))
             for bound in (np.inf, margin)}
    rng = np.random.default_rng(5)
    skipped = 0
    for trial in range(6):
        q = robot.q0.copy()
        q[:3] += [0.25 + 0.04 * trial, rng.uniform(-0.05, 0.05), -0.1 * (trial % 2)]   # into the doorway, crouched
        q[7:] += rng.uniform(-0.4, 0.4, size=model.nv - 6)
        x = np.concatenate([q, np.zeros(model.nv)])
        out = {}
        for bound, cost in costs.items():
            pdata = model.createData()
            pin.computeAllTerms(model, pdata, q, np.zeros(model.nv))
            data = cost.createData(crocoddyl.DataCollectorMultibody(pdata))
            cost.calc(data, x, np.zeros(nu))
            cost.calcDiff(data, x, np.zeros(nu))
            out[bound] = (np.array(data.residual.r), data.cost, np.array(data.Lx), np.array(data.Lxx))
        exact, bounded = out[np.inf][0], out[margin][0]
        assert np.all(bounded <= exact + 1e-12)                       # a lower bound ...
        assert np.all((bounded == exact) | (bounded > margin))        # ... taken only beyond the margin
        probe = costs[np.inf].residual                                # the same for the pair-choosing distances
        assert np.array_equal(np.asarray(probe.distances(pdata)), exact)
        assert np.array_equal(np.asarray(probe.distances(pdata, margin)), bounded)
        assert np.any(exact < margin)                                 # the barrier does act at these poses
        skipped += int(np.sum(bounded != exact))
        assert out[margin][1] == pytest.approx(out[np.inf][1], rel=1e-12, abs=1e-15)
        assert np.allclose(out[margin][2], out[np.inf][2], atol=1e-12) and np.allclose(out[margin][3], out[np.inf][3], atol=1e-12)
    assert skipped > len(pairs)        # and most far pairs skip coal


def test_stacked_frame_residual_matches_crocoddyl_frame_translations():
    """FrameTranslationsResidual (_frames.cpp) against one crocoddyl.ResidualModelFrameTranslation per
    frame, at random configurations: the same residual and Jacobian to 1e-12, computed first (so that
    frame placements left stale by the kinematics would show)."""
    import crocoddyl
    import pinocchio as pin

    from planner_core.dynamic._frames import FrameTranslationsResidual
    from planner_core.frames import FRAMES

    robot = load_robot("g1")
    model = robot.model
    state = crocoddyl.StateMultibody(model)
    nu = model.nv - 6
    ids = [robot.frame_ids[f] for f in FRAMES]
    rng = np.random.default_rng(3)
    references = rng.normal(size=3 * len(ids))
    ours = FrameTranslationsResidual(state, nu, ids, references)
    assert ours.nr == 3 * len(ids)
    costs = crocoddyl.CostModelSum(state, nu)   # its terms run in name order: "a_ours" before the rest
    costs.addCost("a_ours", crocoddyl.CostModelResidual(state, ours), 1.0)
    for k, i in enumerate(ids):
        costs.addCost(f"b_{k}", crocoddyl.CostModelResidual(state, crocoddyl.ResidualModelFrameTranslation(
            state, i, references[3 * k:3 * k + 3], nu)), 1.0)
    for q in robot.random_configurations(5, rng):
        data = model.createData()
        x, u = np.concatenate([q, np.zeros(model.nv)]), np.zeros(nu)
        pin.forwardKinematics(model, data, q)
        pin.computeJointJacobians(model, data, q)   # what computeAllTerms leaves for the costs
        sums = costs.createData(crocoddyl.DataCollectorMultibody(data))
        costs.calc(sums, x, u)
        costs.calcDiff(sums, x, u)
        mine = sums.costs["a_ours"].residual
        for k in range(len(ids)):
            theirs = sums.costs[f"b_{k}"].residual
            np.testing.assert_allclose(mine.r[3 * k:3 * k + 3], theirs.r, atol=1e-12)
            np.testing.assert_allclose(mine.Rx[3 * k:3 * k + 3], theirs.Rx, atol=1e-12)
    with pytest.raises(Exception, match="3 numbers per frame"):
        FrameTranslationsResidual(state, nu, ids, references[:-1])
    with pytest.raises(Exception, match="out of range"):
        FrameTranslationsResidual(state, nu, [len(model.frames)], np.zeros(3))


def test_distance_residual_rejects_bad_indices():
    import crocoddyl

    from planner_core.collision_shapes import obstacle_shapes, robot_shapes
    from planner_core.dynamic.collision import distance_residual

    robot, scene = load_robot("g1"), load_scene("knee_knocker")
    state = crocoddyl.StateMultibody(robot.model)
    shapes, obstacles = robot_shapes(robot), obstacle_shapes(scene)
    with pytest.raises(Exception, match="pair index out of range"):
        distance_residual(state, robot.model.nv - 6, shapes, obstacles, [(0, len(obstacles))])


def test_region_barrier_bounds_frames_not_in_contact_on_a_real_plan():
    """On the planned G1 crossing (coarse knots) every running node bounds each frame not in
    contact by its region box, and the bounds hold the Bézier reference of that node."""
    from planner_core.dynamic._frames import FrameTranslationsResidual

    from planner_core.dynamic.problem import build_problem
    from planner_core.dynamic.region_boxes import frame_boxes
    from planner_core.kinematic import plan_kinematic
    from planner_core.frames import FRAMES
    from planner_core.sequence import load_sequence

    from test_kinematic import SEQUENCES

    robot, scene = load_robot("g1"), load_scene("knee_knocker")
    kin = plan_kinematic(scene, robot, load_sequence(SEQUENCES / "g1_knee_knocker.seq.toml", scene, robot))
    coarse = DynamicOptions().updated({"discretisation.knots": [4] * 5, "solver.initial_guess": "static", "contacts": {"damping": 1.0, "stiffness": 1.0}})
    problem = build_problem(kin, robot, scene, coarse)   # 0.75 s knots: gains stable there (check_contact_gains)
    times = np.array([n.t for n in problem.nodes])
    checked = 0
    for index, (node, model) in enumerate(zip(problem.nodes, problem.problem.runningModels)):
        if node.kind != "running":
            continue
        region = model.differential.costs.costs["stack"].cost.cost("region")
        free = [f for f in FRAMES if f not in node.contacts]     # one stacked barrier, 3 rows per frame
        bounds = region.activation.bounds
        assert isinstance(region.residual, FrameTranslationsResidual)
        assert region.residual.nr == 3 * len(free) == len(bounds.lb), index
        for k, frame in enumerate(free):
            lo, hi = frame_boxes(kin, frame, times[index:index + 1])
            assert np.allclose(bounds.lb[3 * k:3 * k + 3], lo[0]) and np.allclose(bounds.ub[3 * k:3 * k + 3], hi[0])
            reference = problem.references[frame][index]
            assert np.all(lo[0] <= reference + 1e-9) and np.all(reference <= hi[0] + 1e-9)
            checked += 1
    assert checked > 50
