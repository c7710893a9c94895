"""The Crocoddyl shooting problem of the dynamic stage (paper IV-C, eq. 16): ONE problem over the
whole horizon, so the state is continuous where segments meet.

The nodes (nodes.py) and everything else the models are made from (layout.py) come first; `build`
makes one action model per node from them: a running node is a DifferentialActionModelContactFwdDynamics
with its contacts (contacts.py) and costs (costs.py) integrated by Euler, an impulse node an
ActionModelImpulseFwdDynamics, the terminal node the last segment's contacts with the terminal costs.
Torque limits are a control box (SolverBoxFDDP) or, with the fddp method, a barrier. The collision pairs
of each node are an explicit input (collision.pairs_at chooses them at given configurations).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import crocoddyl
import numpy as np
import pinocchio as pin

from . import costs as families
from .collision import pairs_at
from .contacts import contact_models, impulse_models
from .costs import NodeContext, NodeCosts, set_cost_weight
from .initial import with_patch_rotations
from .layout import ProblemLayout, make_layout
from .nodes import Node
from .options import DynamicOptions


@dataclass(eq=False)
class DynamicProblem:
    """The built problem and what is needed to read its solution (not frozen: holds Crocoddyl objects)."""

    problem: crocoddyl.ShootingProblem
    nodes: tuple[Node, ...]
    model: pin.Model                 # the robot's model plus one sole frame per foot
    state: crocoddyl.StateMultibody
    actuation: crocoddyl.ActuationModelFloatingBase
    contact_frame_ids: dict          # planned frame -> model frame id of its contact point
    x0: np.ndarray
    references: dict                 # planned frame -> (len(nodes) × 3) reference positions
    planned_frame_ids: dict = field(default_factory=dict)
    collision_pairs: int = 0
    pairs_per_node: tuple = ()                       # per node, the (shape, obstacle) index pairs with a barrier
    solver: str = "boxfddp"                          # the solver the problem is built for (box or torque barrier)
    contact_costs_per_node: tuple = ()               # per node, (owner, name, weight) of its contact barriers
    fddp: object = field(default=None, repr=False)   # the solver object, made once (solve.solver_of)

    @property
    def contact_costs(self) -> tuple:
        """(owner, name, weight) of every friction, CoP and contact-velocity barrier; the owner is the
        node's CostStack or CostModelSum (cost_weight, set_cost_weight)."""
        return tuple(item for node in self.contact_costs_per_node for item in node)

    def scale_contact_costs(self, factor: float) -> None:
        """Set every friction, CoP and contact-velocity cost to `factor` × its built weight (the
        warm-up: see SolverOptions.warmup_scale)."""
        for owner, name, weight in self.contact_costs:
            set_cost_weight(owner, name, factor * weight)


def between(layout: ProblemLayout, pairs_per_node, index: int) -> tuple[tuple, float]:
    """The pairs with a barrier between knots index-1 and index (those with one at both knots) and
    that interval (s): none after an impulse node or at the first knot (no time passes before them)."""
    nodes = layout.nodes
    if index == 0 or nodes[index - 1].kind != "running" or not layout.options.collision.samples:
        return (), 0.0
    shared = set(map(tuple, pairs_per_node[index])) & set(map(tuple, pairs_per_node[index - 1]))
    return tuple(sorted(shared)), float(nodes[index - 1].dt)


def node_model(ctx: NodeContext):
    """The action model of the node and its contact barriers (owner, name, weight) for the warm-up."""
    layout, node, w = ctx.layout, ctx.node, ctx.layout.options.weights
    if node.kind == "impulse":
        costs = NodeCosts(layout.state, 0)
        families.landing(costs, ctx)
        families.regularisation(costs, ctx, w.posture, w.velocity)
        total, contact_costs = costs.built()
        return crocoddyl.ActionModelImpulseFwdDynamics(layout.state, impulse_models(ctx), total, 0.0, 1e-12, True), contact_costs
    terminal = node.kind == "terminal"
    costs = NodeCosts(layout.state, layout.nu)
    families.tracking(costs, ctx, terminal=terminal)
    families.palm_alignment(costs, ctx)
    families.limits(costs, ctx)
    families.contact_costs(costs, ctx, forces=not terminal)
    families.lift_off(costs, ctx)
    if terminal:
        families.regularisation(costs, ctx, w.terminal_posture, w.terminal_velocity)
    else:
        families.regularisation(costs, ctx, w.posture, w.velocity)
        families.control(costs, ctx)
        families.collision(costs, ctx)
        families.region_barrier(costs, ctx)
    total, contact_costs = costs.built()
    dmodel = crocoddyl.DifferentialActionModelContactFwdDynamics(
        layout.state, layout.actuation, contact_models(ctx), total, layout.options.contacts.inverse_damping, True)
    if layout.method == "boxfddp":
        dmodel.u_lb, dmodel.u_ub = -layout.u_limit, layout.u_limit
    model = crocoddyl.IntegratedActionModelEuler(dmodel, node.dt)
    if layout.method == "boxfddp" and not terminal:
        model.u_lb, model.u_ub = -layout.u_limit, layout.u_limit
    return model, contact_costs


def _context(layout: ProblemLayout, pairs_per_node, index: int) -> NodeContext:
    pairs = tuple(map(tuple, pairs_per_node[index]))
    return NodeContext(layout, index, layout.nodes[index], pairs, *between(layout, pairs_per_node, index))


def build(layout: ProblemLayout, pairs_per_node) -> DynamicProblem:
    """The problem with barriers on `pairs_per_node` (per node, lists of (shape index, obstacle index))."""
    models, contact_costs = zip(*(node_model(_context(layout, pairs_per_node, i)) for i in range(len(layout.nodes))))
    problem = crocoddyl.ShootingProblem(layout.x0, list(models[:-1]), models[-1])
    problem.nthreads = int(layout.options.solver.threads)   # Crocoddyl's default is one thread per core
    return DynamicProblem(problem=problem, nodes=layout.nodes, model=layout.model, state=layout.state,
                          actuation=layout.actuation, contact_frame_ids=dict(layout.contact_ids), x0=layout.x0,
                          references=dict(layout.references), planned_frame_ids=dict(layout.robot.frame_ids),
                          solver=layout.method, **_pair_fields(pairs_per_node, contact_costs))


def rebuild(layout: ProblemLayout, dp: DynamicProblem, pairs_per_node) -> DynamicProblem:
    """`dp` with the collision pairs `pairs_per_node`: only the nodes whose pairs change get new
    models (in place, in dp.problem: the same nodes as `build` would make); the rest are kept."""
    contact_costs = list(dp.contact_costs_per_node)
    for index in range(len(layout.nodes)):
        ctx = _context(layout, pairs_per_node, index)
        if ctx.pairs == dp.pairs_per_node[index] and (ctx.between_pairs, ctx.interval) == between(layout, dp.pairs_per_node, index):
            continue
        model, contact_costs[index] = node_model(ctx)
        dp.problem.updateModel(index, model)
    return replace(dp, **_pair_fields(pairs_per_node, contact_costs))


def _pair_fields(pairs_per_node, contact_costs) -> dict:
    pairs = tuple(tuple(map(tuple, p)) for p in pairs_per_node)
    return dict(pairs_per_node=pairs, collision_pairs=sum(len(p) for p in pairs),
                contact_costs_per_node=tuple(tuple(c) for c in contact_costs))


def build_problem(kin_plan, robot, scene, options: DynamicOptions, collision_configurations=None,
                  method: str = "boxfddp") -> DynamicProblem:
    """The shooting problem (see the module docstring); `collision_configurations` (one q per node)
    choose which collision pairs get a barrier at which knot."""
    layout = with_patch_rotations(make_layout(kin_plan, robot, scene, options, method), collision_configurations)
    return build(layout, pairs_at(layout, collision_configurations))
