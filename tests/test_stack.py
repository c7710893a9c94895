"""The stacked residual costs (planner_core/dynamic/_stack.cpp) against Crocoddyl's CostModelSum of the
same terms, at the shared data of real nodes of the G1 knee-knocker crossing: running nodes in contact
(friction cones, centres of pressure, contact velocities) and in swing (tracking, rotations, region
boxes, collision pairs), impulse nodes and the terminal node. Same cost, gradient and Gauss-Newton
Hessian, to rounding."""

from __future__ import annotations

import crocoddyl
import numpy as np
import pytest

from planner_core.dynamic import DynamicOptions
from planner_core.dynamic._stack import CostStack
from planner_core.dynamic.initial import ik_configurations
from planner_core.dynamic.collision import pairs_at
from planner_core.dynamic.costs import cost_weight
from planner_core.dynamic.layout import make_layout
from planner_core.dynamic.problem import build
from planner_core.kinematic import plan_kinematic
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence

from test_kinematic import SEQUENCES

#: Relative agreement (to the largest entry): the stack sums its terms' products in another order
RTOL = 1e-10


@pytest.fixture(scope="module")
def built():
    """(layout, problem) of the G1 crossing on coarse knots, collision pairs chosen at the IK guess."""
    robot, scene = load_robot("g1"), load_scene("knee_knocker")
    kin = plan_kinematic(scene, robot, load_sequence(SEQUENCES / "g1_knee_knocker.seq.toml", scene, robot))
    coarse = DynamicOptions().updated({"discretisation.knots": [4] * 5, "contacts": {"damping": 1.0, "stiffness": 1.0}})   # (gains stable at 0.75 s)
    layout = make_layout(kin, robot, scene, coarse, "boxfddp")
    return layout, build(layout, pairs_at(layout, ik_configurations(layout)))   # pairs near the sill


@pytest.fixture(scope="module")
def crossing(built):
    _, dp = built
    rng = np.random.default_rng(3)
    nq, nv = dp.model.nq, dp.model.nv
    joints = lambda: np.concatenate([np.zeros(7), 0.05 * rng.standard_normal(nq - 7)])
    xs = [np.concatenate([dp.x0[:nq] + joints(), 0.3 * rng.standard_normal(nv)]) for _ in dp.nodes]
    us = [0.2 * rng.standard_normal(m.nu) for m in dp.problem.runningModels]
    dp.problem.calc(xs, us)
    dp.problem.calcDiff(xs, us)
    return dp, xs, us


def close(mine, theirs):
    mine, theirs = np.asarray(mine), np.asarray(theirs)
    if theirs.size:
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=RTOL * max(1.0, float(np.abs(theirs).max())))


def node_costs(dp, index):
    """(costs model, costs data, shared data, has controls) of node `index` (the last: terminal)."""
    problem = dp.problem
    model, data = ((problem.terminalModel, problem.terminalData) if index == len(dp.nodes) - 1
                   else (problem.runningModels[index], problem.runningDatas[index]))
    if hasattr(model, "differential"):
        return model.differential.costs, data.differential.costs, data.differential.multibody, index < len(dp.nodes) - 1
    return model.costs, data.costs, data.multibody, False   # an impulse node


def test_the_stack_computes_what_a_cost_sum_of_its_terms_computes(crossing):
    dp, xs, us = crossing
    seen = set()
    for index, node in enumerate(dp.nodes):
        costs, datas, shared, controls = node_costs(dp, index)
        stack, stack_data = costs.costs["stack"].cost, datas.costs["stack"]
        assert isinstance(stack, CostStack)
        reference = crocoddyl.CostModelSum(costs.state, costs.nu)
        for name in stack.names:
            reference.addCost(name, stack.cost(name), stack.weight(name))
            seen.add(name.split("_")[0])
        reference_data = reference.createData(shared)
        x = xs[index]
        if controls:
            reference.calc(reference_data, x, us[index])
            reference.calcDiff(reference_data, x, us[index])
        else:
            reference.calc(reference_data, x)
            reference.calcDiff(reference_data, x)
        assert stack_data.cost == pytest.approx(reference_data.cost, rel=1e-12), index
        assert reference_data.cost > 0.0
        for name in ("Lx", "Lxx") + (("Lu", "Lxu", "Luu") if controls else ()):
            close(getattr(stack_data, name), getattr(reference_data, name))
    # every kind of term was compared, the contact barriers included
    assert {"track", "rotation", "region", "collision", "friction", "cop", "contact", "land"} <= seen


def test_the_stack_holds_every_cost_but_the_regularisation(crossing):
    dp, _, _ = crossing
    for index, node in enumerate(dp.nodes):
        costs = node_costs(dp, index)[0]
        names = {item.key() for item in costs.costs}
        assert "stack" in names and names - {"stack"} <= {"posture", "limits", "control"}, index


def test_term_weights_are_read_and_set_by_name(crossing):
    dp, _, _ = crossing
    owner, name, weight = dp.contact_costs[0]
    assert isinstance(owner, CostStack) and cost_weight(owner, name) == weight
    owner.set_weight(name, 2.0 * weight)
    try:
        assert owner.weight(name) == 2.0 * weight
    finally:
        owner.set_weight(name, weight)
    with pytest.raises(Exception, match="no term named 'nothing'"):
        owner.weight("nothing")
    with pytest.raises(Exception, match="must be >= 0"):
        owner.set_weight(name, -1.0)


def test_collision_barriers_between_knots_sit_half_way_through_the_interval_before(built):
    """Node n's collision_between_1 term: the pairs with a barrier at both knots n-1 and n, measured at
    the configuration half-way from knot n-1 to knot n. For a rollout, q[n] = q[n-1] ⊕ v[n] dt, that is
    q[n-1] ⊕ v[n] dt/2: compared with coal distances there (the same cheap bounds beyond the margin)."""
    import pinocchio as pin

    from planner_core.dynamic.collision import distance_residual

    layout, dp = built
    model, rng = dp.model, np.random.default_rng(7)
    margin = layout.options.collision.margin
    checked = 0
    for n in range(1, len(dp.nodes) - 1):
        costs = node_costs(dp, n)[0]
        names = set(costs.costs["stack"].cost.names) if "stack" in [i.key() for i in costs.costs] else set()
        shared = sorted(set(dp.pairs_per_node[n]) & set(dp.pairs_per_node[n - 1]))
        before = dp.nodes[n - 1]
        if before.kind != "running" or dp.nodes[n].kind != "running" or not shared:
            assert "collision_between_1" not in names, n
            continue
        term = costs.costs["stack"].cost.cost("collision_between_1").residual
        assert term.lookback == pytest.approx(before.dt / 2) and term.nr == len(shared)
        q_before = pin.integrate(model, dp.x0[: model.nq], 0.05 * rng.standard_normal(model.nv))
        v = 0.5 * rng.standard_normal(model.nv)                     # rad/s, m/s over the interval
        x = np.concatenate([pin.integrate(model, q_before, v * before.dt), v])
        cost = crocoddyl.CostModelResidual(dp.state, term)
        collector = crocoddyl.DataCollectorMultibody(model.createData())   # (unused: the term computes its own kinematics)
        data = cost.createData(collector)
        cost.calc(data, x, np.zeros(term.nu))
        kinematics = model.createData()
        pin.forwardKinematics(model, kinematics, pin.integrate(model, q_before, v * before.dt / 2))
        probe = distance_residual(dp.state, term.nu, layout.shapes, layout.obstacles, shared)
        np.testing.assert_allclose(data.residual.r, probe.distances(kinematics, margin), rtol=0, atol=1e-6)   # GJK tolerance
        checked += 1
    assert checked >= 3
