"""The cost families of one node, each a function of the node's context (NodeContext) adding its terms.

Per running knot (weights in DynamicWeights): translation of every planned frame not in contact to its
Bézier reference (by role: motion, fixed, knee, free), the orientation of swing feet and of the torso,
posture and velocity regularisation, torques normalised by their limits, a contact point at rest at
its lift-off knot (the first after its contact ends); quadratic barriers on the
friction cone (μ per surface, cone axis = the surface normal, so a hand on a jamb has a horizontal
cone), on the centre-of-pressure box of every foot, on joint position and velocity limits, on every
frame not in contact staying in a box inside its IRIS region (region_boxes), and on coal distances to
the obstacles. The frames' tracking and their region boxes are one stacked residual each
(_frames.cpp), the per-frame weights and bounds in the activation. Every cost but the REGULARISATION
terms goes into one CostStack per node (_stack.cpp: the same cost and derivatives as a CostModelSum of
them, in a fraction of the time). The terminal node asks for the final references, the standing
posture and zero velocity; an impulse node for the landing frames' placement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import crocoddyl
import numpy as np
import pinocchio as pin

from ..frames import FEET, FRAMES, HANDS
from . import _frames   # the stacked frame-position residual (compiled)
from . import _stack    # residual costs summed as one, their Gauss-Newton Hessian one product (compiled)
from .collision import distance_residual, pair_lower_bounds
from .layout import ProblemLayout
from .nodes import Node

BIG = 1e10

#: Costs that stay Crocoddyl's own terms of a node's CostModelSum: their residuals (state, control)
#: compute the Gauss-Newton Hessian from their Jacobians' structure, cheaper than any product
REGULARISATION = ("posture", "limits", "control", "torque_limits")


@dataclass(frozen=True, eq=False)
class NodeContext:
    """One node as its costs see it: the layout, the node and its index, its collision pairs (and
    those between the previous knot and it, over `interval` s)."""

    layout: ProblemLayout
    index: int
    node: Node
    pairs: tuple = ()
    between_pairs: tuple = ()
    interval: float = 0.0

    def reference(self, frame: str) -> np.ndarray:
        return self.layout.references[frame][self.index]

    def contact_point(self, hand: str) -> np.ndarray:
        """Where hand `hand`'s contact point is held at this node (m): its patch on the surface it holds,
        patch depth below the hand frame's reference along the surface normal; the reference itself for
        a hand without a patch."""
        patch = self.layout.robot.hand_patches.get(hand)
        if patch is None:
            return self.reference(hand)
        surface = self.layout.kin.planned.contacts[self.node.segment][hand]
        return self.reference(hand) - patch.depth * np.asarray(surface.normal, dtype=float)

    def sole_placement(self, foot: str) -> pin.SE3:
        """The planned sole frame at this node: the foot's reference, flat as when standing."""
        return pin.SE3(self.layout.sole_rotation0[foot], self.reference(foot) + self.layout.sole_offset[foot])


class NodeCosts:
    """The costs of one node while it is built: the REGULARISATION terms go to its CostModelSum, every
    other one into its CostStack (added to the sum as "stack", weight 1, by `built`)."""

    def __init__(self, state, nu: int):
        self.state, self.nu = state, nu
        self.total = crocoddyl.CostModelSum(state, nu)
        self.terms: list = []            # (name, CostModelResidual, weight) for the stack
        self.contact: list[str] = []     # names of the contact barriers (the warm-up scales them)

    def add(self, name: str, residual, weight: float, activation=None, contact: bool = False) -> None:
        """Add a residual cost; `contact` marks the contact barriers that the warm-up scales."""
        cost = (crocoddyl.CostModelResidual(self.state, activation, residual) if activation is not None
                else crocoddyl.CostModelResidual(self.state, residual))
        if name in REGULARISATION:
            self.total.addCost(name, cost, weight)
        else:
            self.terms.append((name, cost, weight))
        if contact:
            self.contact.append(name)

    def built(self):
        """(the CostModelSum, [(owner, name, weight) of every contact barrier])."""
        owners = {}
        if self.terms:
            stack = _stack.CostStack(self.state, self.nu, self.terms)
            self.total.addCost("stack", stack, 1.0)
            owners = {name: stack for name, _, _ in self.terms}
        contact = [(owners.get(name, self.total), name, cost_weight(owners.get(name, self.total), name))
                   for name in self.contact]
        return self.total, contact


def cost_weight(owner, name: str) -> float:
    """The weight of cost `name` in `owner` (a CostModelSum or a CostStack)."""
    return owner.weight(name) if isinstance(owner, _stack.CostStack) else owner.costs[name].weight


def set_cost_weight(owner, name: str, weight: float) -> None:
    if isinstance(owner, _stack.CostStack):
        owner.set_weight(name, weight)
    else:
        owner.costs[name].weight = weight


def regularisation(costs: NodeCosts, ctx: NodeContext, posture_weight: float, velocity_weight: float) -> None:
    layout = ctx.layout
    nv = layout.model.nv
    weights = np.concatenate([np.zeros(6), np.ones(nv - 6), np.full(nv, math.sqrt(velocity_weight / posture_weight))])
    costs.add("posture", crocoddyl.ResidualModelState(layout.state, layout.x0, costs.nu), posture_weight,
              crocoddyl.ActivationModelWeightedQuad(weights**2))


def limits(costs: NodeCosts, ctx: NodeContext) -> None:
    layout = ctx.layout
    nv = layout.model.nv
    lower, upper, vmax = layout.joint_bounds
    lb = np.concatenate([np.full(6, -BIG), lower, np.full(6, -BIG), -vmax])
    ub = np.concatenate([np.full(6, BIG), upper, np.full(6, BIG), vmax])
    xref = np.concatenate([pin.neutral(layout.model), np.zeros(nv)])
    costs.add("limits", crocoddyl.ResidualModelState(layout.state, xref, costs.nu), layout.options.weights.joint_limits,
              crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb, ub)))


def contact_costs(costs: NodeCosts, ctx: NodeContext, forces: bool = True) -> None:
    """Per contact: the contact point at rest and, with `forces`, barriers on its friction cone and
    (feet) centre of pressure. The terminal node gets no force barriers: Crocoddyl's state-only
    terminal calc solves no contact forces (they stay 0), so there a barrier is a constant (measured:
    the normal-force margin's, 90 of G1's final cost 2577) with no gradient."""
    layout, node = ctx.layout, ctx.node
    options, w = layout.options.contacts, layout.options.weights
    for frame in node.contacts:
        surface = layout.kin.planned.contacts[node.segment][frame]
        R = layout.surface_rotations[tuple(np.asarray(surface.normal, dtype=float))]
        fid = layout.contact_ids[frame]
        # Euler-discretised contacts drift by O(dt · J̇ v): penalise the contact point's velocity
        velocity = crocoddyl.ResidualModelFrameVelocity(layout.state, fid, pin.Motion.Zero(), pin.LOCAL_WORLD_ALIGNED, costs.nu)
        weights = np.ones(6) if frame in FEET else np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
        costs.add(f"contact_velocity_{frame}", velocity, w.contact_velocity, crocoddyl.ActivationModelWeightedQuad(weights),
                  contact=True)
        if not forces:
            continue
        mu = (1.0 - options.friction_margin) * options.mu(surface.name)
        least = options.normal_force_margin * layout.robot.mass * 9.81
        cone = crocoddyl.FrictionCone(R, mu, options.friction_facets, True, least if frame in FEET else max(least, options.hand_min_force))
        costs.add(f"friction_{frame}", crocoddyl.ResidualModelContactFrictionCone(layout.state, fid, cone, costs.nu),
                  w.friction * layout.weight_scale,
                  crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(cone.lb, cone.ub)), contact=True)
        if frame in FEET:
            half = np.asarray(layout.robot.sole_half_extents[frame]) * (1.0 - options.cop_margin)
            support = crocoddyl.CoPSupport(R, 2.0 * half)
            costs.add(f"cop_{frame}", crocoddyl.ResidualModelContactCoPPosition(layout.state, fid, support, costs.nu),
                      w.cop * layout.weight_scale,
                      crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(support.lb, support.ub)), contact=True)


def lift_off(costs: NodeCosts, ctx: NodeContext) -> None:
    """At the first knot after a contact ends (its lift-off knot t1), that contact point's velocity at
    rest, as in contact (weight contact_velocity): the last contact step holds it to first order only,
    and a leg folding at speed there (4 rad/s at a knee) moved a sole 3-5 mm off its surface."""
    layout, node = ctx.layout, ctx.node
    j = node.segment
    if node.kind != "running" or j == 0 or abs(node.t - float(layout.kin.sequence.times[j])) > 1e-9:
        return
    for frame in layout.kin.planned.contacts[j - 1]:
        if frame in node.contacts or frame not in FEET + HANDS:
            continue
        velocity = crocoddyl.ResidualModelFrameVelocity(layout.state, layout.contact_ids[frame], pin.Motion.Zero(),
                                                        pin.LOCAL_WORLD_ALIGNED, costs.nu)
        weights = np.ones(6) if frame in FEET else np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
        costs.add(f"lift_off_velocity_{frame}", velocity, layout.options.weights.contact_velocity,
                  crocoddyl.ActivationModelWeightedQuad(weights), contact=True)


def track_weight(ctx: NodeContext, frame: str, terminal: bool) -> float:
    """The tracking weight of a frame not in contact, by its role in the node's segment."""
    w = ctx.layout.options.weights
    role = ctx.layout.kin.sequence.segments[ctx.node.segment].role(frame)
    if terminal:
        return w.terminal_track if role != "free" else w.track_free
    if role == "free":
        return w.track_free
    if frame in ("LK", "RK"):
        return w.track_knee
    return w.track_motion if role == "motion" else w.track_fixed


def tracking(costs: NodeCosts, ctx: NodeContext, terminal: bool = False) -> None:
    layout, node, w = ctx.layout, ctx.node, ctx.layout.options.weights
    frame_ids = layout.robot.frame_ids
    tracked = [(frame, track_weight(ctx, frame, terminal)) for frame in FRAMES if frame not in node.contacts]
    if tracked:   # one stacked residual, the frames' weights in its activation (see _frames.cpp)
        residual = _frames.FrameTranslationsResidual(layout.state, costs.nu, [frame_ids[f] for f, _ in tracked],
                                                      np.concatenate([ctx.reference(f) for f, _ in tracked]))
        costs.add("track", residual, 1.0, crocoddyl.ActivationModelWeightedQuad(np.repeat([w for _, w in tracked], 3)))
    for foot in FEET:
        if foot not in node.contacts:
            residual = crocoddyl.ResidualModelFrameRotation(layout.state, frame_ids[foot], layout.rotation0[foot], costs.nu)
            costs.add(f"rotation_{foot}", residual, w.foot_rotation)
    residual = crocoddyl.ResidualModelFrameRotation(layout.state, frame_ids["T"], layout.rotation0["T"], costs.nu)
    costs.add("rotation_T", residual, w.torso_rotation)


def palm_alignment(costs: NodeCosts, ctx: NodeContext) -> None:
    """A hand holding with its contact patch: the patch's normal against the surface's. The residual is
    the patch frame's rotation error from layout.patch_rotations (rad, in that reference's axes), its
    spin about the normal left free (weight 0)."""
    layout = ctx.layout
    for hand in HANDS:
        if hand in ctx.node.contacts and hand in layout.patch_rotations:
            residual = crocoddyl.ResidualModelFrameRotation(layout.state, layout.contact_ids[hand],
                                                            layout.patch_rotations[hand][ctx.index], costs.nu)
            costs.add(f"palm_{hand}", residual, layout.options.weights.hand_alignment,
                      crocoddyl.ActivationModelWeightedQuad(np.array([1.0, 1.0, 0.0])))


def control(costs: NodeCosts, ctx: NodeContext) -> None:
    layout = ctx.layout
    activation = crocoddyl.ActivationModelWeightedQuad(1.0 / layout.u_limit**2)
    costs.add("control", crocoddyl.ResidualModelControl(layout.state, costs.nu), layout.options.weights.control, activation)
    if layout.method == "fddp":   # torque limits as a barrier when the solver has no control box
        bound = layout.options.limits.torque_barrier_fraction * layout.u_limit
        costs.add("torque_limits", crocoddyl.ResidualModelControl(layout.state, costs.nu), layout.options.weights.torque_limits,
                  crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(-bound, bound)))


def region_barrier(costs: NodeCosts, ctx: NodeContext) -> None:
    """Frames not in contact stay in a box inside their region (see region_boxes)."""
    layout = ctx.layout
    frames = [f for f in FRAMES if f not in ctx.node.contacts and f in layout.boxes]
    if not frames:
        return
    residual = _frames.FrameTranslationsResidual(layout.state, costs.nu, [layout.robot.frame_ids[f] for f in frames],
                                                  np.zeros(3 * len(frames)))
    bounds = crocoddyl.ActivationBounds(np.concatenate([layout.boxes[f][0][ctx.index] for f in frames]),
                                        np.concatenate([layout.boxes[f][1][ctx.index] for f in frames]))
    costs.add("region", residual, layout.options.weights.region, crocoddyl.ActivationModelQuadraticBarrier(bounds))


def collision(costs: NodeCosts, ctx: NodeContext) -> None:
    """Barriers on the node's collision pairs at the knot and on its between-pairs at
    collision.samples configurations evenly spaced over the interval before it."""
    layout = ctx.layout
    samples, margin = layout.options.collision.samples, layout.options.collision.margin
    for name, chosen, lookback in [("collision", ctx.pairs, 0.0)] + [
            (f"collision_between_{j}", ctx.between_pairs, ctx.interval * j / (samples + 1)) for j in range(1, samples + 1)]:
        if not chosen:
            continue
        # the barrier acts below the margin only: farther pairs may skip coal (see distance_residual)
        residual = distance_residual(layout.state, costs.nu, layout.shapes, layout.obstacles, chosen, margin, lookback)
        bounds = crocoddyl.ActivationBounds(pair_lower_bounds(layout, ctx.node, chosen), np.full(len(chosen), BIG))
        costs.add(name, residual, layout.options.weights.collision, crocoddyl.ActivationModelQuadraticBarrier(bounds))


def landing(costs: NodeCosts, ctx: NodeContext) -> None:
    """At an impulse node: a sole lands flat where planned, a hand at its point."""
    layout, node = ctx.layout, ctx.node
    new = set(node.contacts) - set(layout.kin.planned.contacts[node.segment - 1])
    for frame in sorted(new):
        fid = layout.contact_ids[frame]
        residual = (crocoddyl.ResidualModelFramePlacement(layout.state, fid, ctx.sole_placement(frame), 0) if frame in FEET
                    else crocoddyl.ResidualModelFrameTranslation(layout.state, fid, ctx.contact_point(frame), 0))
        costs.add(f"land_{frame}", residual, layout.options.weights.impulse_track)
