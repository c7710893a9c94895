"""The Crocoddyl shooting problem of the dynamic stage (paper IV-C, eq. 16): ONE problem over the
whole horizon, so the state is continuous where segments meet.

Nodes, in time order. Segment j has N_j running knots of dt_j = duration_j / N_j with the contacts of
`planned.contacts[j]`: a ContactModel6D at the sole centre of each foot in contact (a frame added to a
private copy of the model, so friction and centre of pressure are taken about the sole) and a
ContactModel3D at each hand in contact; both in LOCAL_WORLD_ALIGNED, so contact forces are world-axes
forces on the robot, with Baumgarte gains towards the planned placement (a sole flat at its Bézier
target, a hand at its point) so that the discretised contacts do not drift. Where a contact is made (a
frame in contact in segment j+1 but not in j) an ActionModelImpulseFwdDynamics with all contacts of
segment j+1 joins them (the landing velocity goes to zero there) and costs the landing frame's
placement (sole: position and orientation). A terminal node holds the last segment's contacts.

Costs per running knot (weights in DynamicWeights): translation of every planned frame to its Bézier
reference (by role: motion, fixed, knee, free; frames in contact are held by the contact), foot
orientation of swing feet, torso orientation, posture and velocity regularisation, torques normalised
by their limits; quadratic barriers on the friction cone (μ per surface, cone axis = the surface
normal, so a hand on a jamb has a horizontal cone), on the centre-of-pressure box of every foot, on
joint position and velocity limits, on every frame not in contact staying in a box inside its IRIS
region (region_boxes), and optionally on coal distances to the obstacles. The frames' tracking and
their region boxes are one stacked residual each (_frames.cpp), the per-frame weights and bounds in
the activation. Every cost but the state and control regularisation (posture, limits, control) is a
term of one CostStack per node (_stack.cpp: the same cost and derivatives as a CostModelSum of them, in
a fraction of the time). Torque limits are a
control box (SolverBoxFDDP). The terminal node asks for the final references, standing posture and
zero velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import crocoddyl
import numpy as np
import pinocchio as pin

from ..errors import SpecError
from ..sequence import FEET, FRAMES, HANDS
from . import _frames   # the stacked frame-position residual (compiled)
from . import _stack    # residual costs summed as one, their Gauss-Newton Hessian one product (compiled)
from .collision import distance_residual, obstacle_shapes, robot_shapes
from .options import DynamicOptions
from .region_boxes import frame_boxes

BIG = 1e10
SOLE_FRAME = "mcplan_sole_{}"


@dataclass(frozen=True)
class Node:
    """One shooting node: kind 'running' | 'impulse' | 'terminal', its segment, time t (s), step dt (s),
    and the planned frames in contact."""

    kind: str
    segment: int
    t: float
    dt: float
    contacts: tuple[str, ...]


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
    surfaces: dict = field(default_factory=dict)   # (segment, frame) -> Surface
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
        warm-up: see DynamicOptions.warmup_scale)."""
        for owner, name, weight in self.contact_costs:
            set_cost_weight(owner, name, factor * weight)


#: Costs that stay Crocoddyl's own terms of a node's CostModelSum: their residuals (state, control)
#: compute the Gauss-Newton Hessian from their Jacobians' structure, cheaper than any product
REGULARISATION = ("posture", "limits", "control", "torque_limits")


class NodeCosts:
    """The costs of one node while it is built: the REGULARISATION terms go to its CostModelSum, every
    other one into its CostStack (added to the sum as "stack", weight 1, by `built`)."""

    def __init__(self, state, nu: int):
        self.state, self.nu = state, nu
        self.total = crocoddyl.CostModelSum(state, nu)
        self.terms: list = []            # (name, CostModelResidual, weight) for the stack
        self.contact: list[str] = []     # names of the contact barriers (the warm-up scales them)

    def add(self, name: str, cost, weight: float, contact: bool = False) -> None:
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


def knots_per_segment(kin_plan, options: DynamicOptions) -> tuple[int, ...]:
    segments = kin_plan.sequence.segments
    if options.discretisation.knots is not None:
        if len(options.discretisation.knots) != len(segments):
            raise SpecError("DynamicOptions", "knots", f"{len(options.discretisation.knots)} knot counts for {len(segments)} segments")
        return tuple(int(k) for k in options.discretisation.knots)
    return tuple(max(2, int(math.ceil(s.duration / options.discretisation.dt - 1e-9))) for s in segments)


def build_nodes(kin_plan, options: DynamicOptions) -> tuple[Node, ...]:
    times = kin_plan.sequence.times
    planned = kin_plan.planned
    nodes = []
    counts = knots_per_segment(kin_plan, options)
    for j, count in enumerate(counts):
        contacts = tuple(f for f in FRAMES if f in planned.contacts[j])
        if j > 0:
            previous = set(planned.contacts[j - 1])
            if set(contacts) - previous:
                nodes.append(Node("impulse", j, float(times[j]), 0.0, contacts))
        dt = (times[j + 1] - times[j]) / count
        if contacts:
            check_contact_gains(options, dt, j)
        for k in range(count):
            nodes.append(Node("running", j, float(times[j] + k * dt), float(dt), contacts))
    last = len(counts) - 1
    nodes.append(Node("terminal", last, float(times[-1]), 0.0, tuple(f for f in FRAMES if f in planned.contacts[last])))
    return tuple(nodes)


def check_contact_gains(options: DynamicOptions, dt: float, segment: int) -> None:
    """Raise SpecError unless the Baumgarte contact gains are stable at knot spacing `dt` (s).

    Under the symplectic Euler step the contact error e and its rate v follow
    v' = (1 - kd dt) v - kp dt e, e' = e + dt v': stable iff kd dt < 2 and kp dt² < 4 - 2 kd dt.
    Beyond that FDDP stalls at once (measured at dt 0.08 s with the default gains)."""
    kd, kp = options.contacts.damping, options.contacts.stiffness
    if kd * dt < 2.0 and kp * dt**2 < 4.0 - 2.0 * kd * dt:
        return
    field = "contacts.damping" if kd * dt >= 2.0 else "contacts.stiffness"
    raise SpecError("DynamicOptions", field,
                    f"segment {segment + 1}: knots {dt:.3f} s apart with contacts.damping {kd:g} /s and contacts.stiffness "
                    f"{kp:g} /s² make the discretised contacts unstable (needs kd·dt < 2 and kp·dt² < 4 - 2 kd·dt): "
                    "use more knots or lower gains")


def model_with_soles(robot, armature: float = 0.0) -> tuple[pin.Model, dict]:
    """A copy of the robot's model with a frame at each foot's sole centre (axes: world axes at q0)
    and at least `armature` (kg·m²) of reflected rotor inertia on every actuated joint."""
    model = pin.Model(robot.model)
    if armature:
        values = model.armature.copy()
        values[6:] = np.maximum(values[6:], armature)
        model.armature = values
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q0)
    ids = {}
    pin.forwardKinematics(model, data, robot.q0)
    for foot in FEET:
        fid = robot.frame_ids[foot]
        joint = sole_joint(model, model.frames[fid].parentJoint)
        sole = data.oMf[fid].translation + np.asarray(robot.sole_offset[foot])
        oMi = data.oMi[joint]
        local = pin.SE3(oMi.rotation.T, oMi.rotation.T @ (sole - oMi.translation))   # world axes at q0
        ids[foot] = model.addFrame(pin.Frame(SOLE_FRAME.format(foot), joint, model.getFrameId(model.names[joint]),
                                             local, pin.FrameType.OP_FRAME))
    for hand in HANDS:
        ids[hand] = robot.frame_ids[hand]
    return model, ids


def sole_joint(model: pin.Model, joint: int) -> int:
    """The last joint of the chain below `joint`: the body that carries the sole (the foot frame may
    sit on an ankle link above it, e.g. G1's ankle pitch link above the roll joint)."""
    while len(model.children[joint]) == 1:
        joint = model.children[joint][0]
    return joint


def surface_rotation(normal: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """Rotation whose z axis is `normal` and whose x axis is the walking direction (yaw) projected."""
    z = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    x = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    x = x - z * (x @ z)
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 0.0, 1.0]) - z * z[2]
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class ProblemBuilder:
    """Builds the shooting problem in two steps: the constructor lays out the nodes, the model with
    sole frames, x0 and every frame's reference per node (cheap: what the IK guess needs), and
    `build` creates the Crocoddyl models (with collision pairs chosen at given configurations)."""

    def __init__(self, kin_plan, robot, scene, options: DynamicOptions, shapes=None):
        """`shapes`: the robot's collision shapes (collision.robot_shapes), when already built."""
        # plan_dynamic builds one problem per solver; alone, "auto" starts with BoxFDDP
        self.method = "boxfddp" if options.solver.method == "auto" else options.solver.method
        self.kin, self.robot, self.scene, self.options = kin_plan, robot, scene, options
        self.w = options.weights
        self.model, self.contact_ids = model_with_soles(robot, options.model.armature)
        self.state = crocoddyl.StateMultibody(self.model)
        self.actuation = crocoddyl.ActuationModelFloatingBase(self.state)
        self.nu = self.actuation.nu
        start = kin_plan.sequence.start_in(scene)
        self.x0 = np.concatenate([robot.standing_configuration(start), np.zeros(self.model.nv)])
        self.yaw = float(start.yaw)
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.x0[: self.model.nq])
        self.rotation0 = {f: data.oMf[robot.frame_ids[f]].rotation.copy() for f in ("T", "LF", "RF")}
        self.sole_rotation0 = {f: data.oMf[self.contact_ids[f]].rotation.copy() for f in FEET}
        self.sole_offset = {f: data.oMf[self.contact_ids[f]].translation - data.oMf[robot.frame_ids[f]].translation
                            for f in FEET}
        self.q_posture = self.x0.copy()
        self.u_limit = options.limits.torque_fraction * np.asarray(robot.torque_limit, dtype=float)
        if not (options.collision.enabled and scene.obstacles):
            shapes = ()
        self.shapes = robot_shapes(robot) if shapes is None else tuple(shapes)
        self.obstacles = obstacle_shapes(scene) if self.shapes else ()
        self.weight_scale = 1.0 / (robot.mass * 9.81) ** 2   # force residuals (N) relative to body weight
        self.nodes = build_nodes(kin_plan, options)
        self._rotations: dict = {}          # surface normal -> surface_rotation (see _surface_rotation)
        times = np.array([n.t for n in self.nodes])
        self.references = {f: kin_plan.trajectories[f].position(times) for f in FRAMES}

    # ---------------------------------------------------------------- costs
    def _add(self, costs: "NodeCosts", name, residual, weight, activation=None, contact=False):
        """Add a cost; `contact` marks the contact barriers that the warm-up scales (ContactCosts)."""
        cost = (crocoddyl.CostModelResidual(self.state, activation, residual) if activation is not None
                else crocoddyl.CostModelResidual(self.state, residual))
        costs.add(name, cost, weight, contact)

    def _regularisation(self, costs, posture_weight, velocity_weight, nu=None):
        nu = self.nu if nu is None else nu
        nv = self.model.nv
        weights = np.concatenate([np.zeros(6), np.ones(nv - 6), np.full(nv, math.sqrt(velocity_weight / posture_weight))])
        self._add(costs, "posture", crocoddyl.ResidualModelState(self.state, self.q_posture, nu), posture_weight,
                  crocoddyl.ActivationModelWeightedQuad(weights**2))

    def joint_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint-limit barrier's bounds: lower and upper positions (rad; joint_limit_margin inside
        the limits, but never excluding the standing pose: Valkyrie stands with its neck at a limit)
        and speeds (rad/s; velocity_limit_fraction of the limits)."""
        margin = self.options.limits.joint_margin
        standing = self.x0[7: self.model.nq]
        lower = np.minimum(self.robot.position_lower + margin, standing)
        upper = np.maximum(self.robot.position_upper - margin, standing)
        return lower, upper, self.options.limits.velocity_fraction * np.asarray(self.robot.velocity_limit)

    def _limits(self, costs):
        nv = self.model.nv
        lower, upper, vmax = self.joint_bounds()
        lb = np.concatenate([np.full(6, -BIG), lower, np.full(6, -BIG), -vmax])
        ub = np.concatenate([np.full(6, BIG), upper, np.full(6, BIG), vmax])
        xref = np.concatenate([pin.neutral(self.model), np.zeros(nv)])
        self._add(costs, "limits", crocoddyl.ResidualModelState(self.state, xref, self.nu), self.w.joint_limits,
                  crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb, ub)))

    def _contact_costs(self, costs, node: Node, forces: bool = True):
        """Per contact: the contact point at rest and, with `forces`, barriers on its friction cone and
        (feet) centre of pressure. The terminal node gets no force barriers: Crocoddyl's state-only
        terminal calc solves no contact forces (they stay 0), so there a barrier is a constant (measured:
        the normal-force margin's, 90 of G1's final cost 2577) with no gradient."""
        planned = self.kin.planned
        for frame in node.contacts:
            surface = planned.contacts[node.segment][frame]
            R = self._surface_rotation(surface)
            # Euler-discretised contacts drift by O(dt · J̇ v): penalise the contact point's velocity
            velocity = crocoddyl.ResidualModelFrameVelocity(self.state, self.contact_ids[frame], pin.Motion.Zero(),
                                                            pin.LOCAL_WORLD_ALIGNED, self.nu)
            weights = np.ones(6) if frame in FEET else np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
            self._add(costs, f"contact_velocity_{frame}", velocity, self.w.contact_velocity,
                      crocoddyl.ActivationModelWeightedQuad(weights), contact=True)
            if not forces:
                continue
            mu = (1.0 - self.options.contacts.friction_margin) * self.options.contacts.mu(surface.name)
            cone = crocoddyl.FrictionCone(R, mu, self.options.contacts.friction_facets, True,
                                          self.options.contacts.normal_force_margin * self.robot.mass * 9.81)
            self._add(costs, f"friction_{frame}",
                      crocoddyl.ResidualModelContactFrictionCone(self.state, self.contact_ids[frame], cone, self.nu),
                      self.w.friction * self.weight_scale, crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(cone.lb, cone.ub)),
                      contact=True)
            if frame in FEET:
                half = np.asarray(self.robot.sole_half_extents[frame]) * (1.0 - self.options.contacts.cop_margin)
                support = crocoddyl.CoPSupport(R, 2.0 * half)
                self._add(costs, f"cop_{frame}",
                          crocoddyl.ResidualModelContactCoPPosition(self.state, self.contact_ids[frame], support, self.nu),
                          self.w.cop * self.weight_scale, crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(support.lb, support.ub)),
                          contact=True)

    def _surface_rotation(self, surface) -> np.ndarray:
        """surface_rotation of a contact surface at the start's yaw, computed once per surface normal."""
        key = tuple(np.asarray(surface.normal, dtype=float))
        if key not in self._rotations:
            self._rotations[key] = surface_rotation(surface.normal, self.yaw)
        return self._rotations[key]

    def _tracking(self, costs, node: Node, refs: dict, scale: float = 1.0, terminal: bool = False):
        segment = self.kin.sequence.segments[node.segment]
        tracked = []   # (frame, weight) of every frame not in contact
        for frame in FRAMES:
            if frame in node.contacts:
                continue
            role = segment.role(frame)
            if terminal:
                weight = self.w.terminal_track if role != "free" else self.w.track_free
            elif role == "free":
                weight = self.w.track_free
            elif frame in ("LK", "RK"):
                weight = self.w.track_knee
            elif role == "motion":
                weight = self.w.track_motion
            else:
                weight = self.w.track_fixed
            tracked.append((frame, scale * weight))
        if tracked:   # one stacked residual, the frames' weights in its activation (see _frames.cpp)
            residual = _frames.FrameTranslationsResidual(self.state, self.nu, [self.robot.frame_ids[f] for f, _ in tracked],
                                                          np.concatenate([refs[f] for f, _ in tracked]))
            self._add(costs, "track", residual, 1.0, crocoddyl.ActivationModelWeightedQuad(np.repeat([w for _, w in tracked], 3)))
        for foot in FEET:
            if foot not in node.contacts:
                residual = crocoddyl.ResidualModelFrameRotation(self.state, self.robot.frame_ids[foot], self.rotation0[foot], self.nu)
                self._add(costs, f"rotation_{foot}", residual, scale * self.w.foot_rotation)
        residual = crocoddyl.ResidualModelFrameRotation(self.state, self.robot.frame_ids["T"], self.rotation0["T"], self.nu)
        self._add(costs, "rotation_T", residual, scale * self.w.torso_rotation)

    def _control(self, costs):
        activation = crocoddyl.ActivationModelWeightedQuad(1.0 / self.u_limit**2)
        self._add(costs, "control", crocoddyl.ResidualModelControl(self.state, self.nu), self.w.control, activation)
        if self.method == "fddp":   # torque limits as a barrier when the solver has no control box
            bound = self.options.limits.torque_barrier_fraction * self.u_limit
            self._add(costs, "torque_limits", crocoddyl.ResidualModelControl(self.state, self.nu), self.w.torque_limits,
                      crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(-bound, bound)))

    def _region_barrier(self, costs, node: Node, index: int):
        """Frames not in contact stay in a box inside their region (see region_boxes)."""
        frames = [f for f in FRAMES if f not in node.contacts and f in self.boxes]   # synthetic plans have no regions
        if not frames:
            return
        residual = _frames.FrameTranslationsResidual(self.state, self.nu, [self.robot.frame_ids[f] for f in frames], np.zeros(3 * len(frames)))
        bounds = crocoddyl.ActivationBounds(np.concatenate([self.boxes[f][0][index] for f in frames]),
                                            np.concatenate([self.boxes[f][1][index] for f in frames]))
        self._add(costs, "region", residual, self.w.region, crocoddyl.ActivationModelQuadraticBarrier(bounds))

    def _collision(self, costs, pairs, between_pairs, interval: float):
        """Barriers on the collision `pairs` at the knot and on `between_pairs` at collision_samples
        configurations evenly spaced over the `interval` (s) before it (see DynamicOptions)."""
        samples = self.options.collision.samples
        for name, chosen, lookback in [("collision", pairs, 0.0)] + [
                (f"collision_between_{j}", between_pairs, interval * j / (samples + 1)) for j in range(1, samples + 1)]:
            if not chosen:
                continue
            # the barrier acts below the margin only: farther pairs may skip coal (see distance_residual)
            residual = distance_residual(self.state, self.nu, self.shapes, self.obstacles, chosen,
                                         self.options.collision.margin, lookback)
            bounds = crocoddyl.ActivationBounds(np.full(len(chosen), self.options.collision.margin), np.full(len(chosen), BIG))
            self._add(costs, name, residual, self.w.collision, crocoddyl.ActivationModelQuadraticBarrier(bounds))

    def _between(self, pairs_per_node, index: int) -> tuple[tuple, float]:
        """The pairs with a barrier between knots index-1 and index (those with one at both knots) and
        that interval (s): none after an impulse node or at the first knot (no time passes before them)."""
        if index == 0 or self.nodes[index - 1].kind != "running" or not self.options.collision.samples:
            return (), 0.0
        shared = set(map(tuple, pairs_per_node[index])) & set(map(tuple, pairs_per_node[index - 1]))
        return tuple(sorted(shared)), float(self.nodes[index - 1].dt)

    # ---------------------------------------------------------------- contacts
    def _contacts(self, node: Node):
        contacts = crocoddyl.ContactModelMultiple(self.state, self.nu)
        gains = np.array([self.options.contacts.stiffness, self.options.contacts.damping])
        refs = self.references
        for frame in node.contacts:
            fid = self.contact_ids[frame]
            if frame in FEET:
                model = crocoddyl.ContactModel6D(self.state, fid, self._sole_placement(frame), pin.LOCAL_WORLD_ALIGNED, self.nu, gains)
            else:
                model = crocoddyl.ContactModel3D(self.state, fid, refs[frame][self._index], pin.LOCAL_WORLD_ALIGNED, self.nu, gains)
            contacts.addContact(f"contact_{frame}", model)
        return contacts

    def _sole_placement(self, foot: str) -> pin.SE3:
        """The planned sole frame at the current knot: the foot's reference, flat as when standing."""
        return pin.SE3(self.sole_rotation0[foot], self.references[foot][self._index] + self.sole_offset[foot])

    def _impulses(self, node: Node):
        impulses = crocoddyl.ImpulseModelMultiple(self.state)
        for frame in node.contacts:
            fid = self.contact_ids[frame]
            model = (crocoddyl.ImpulseModel6D(self.state, fid, pin.LOCAL_WORLD_ALIGNED) if frame in FEET
                     else crocoddyl.ImpulseModel3D(self.state, fid, pin.LOCAL_WORLD_ALIGNED))
            impulses.addImpulse(f"impulse_{frame}", model)
        return impulses

    # ---------------------------------------------------------------- nodes
    def build(self, collision_configurations=None, pairs_per_node=None) -> DynamicProblem:
        """The problem, with collision pairs chosen at `collision_configurations` (one q per node) or
        given per node as `pairs_per_node` (lists of (shape index, obstacle index))."""
        nodes = self.nodes
        times = np.array([n.t for n in nodes])
        boxes = {f: frame_boxes(self.kin, f, times) for f in FRAMES} if self.options.collision.region_barrier and self.scene.obstacles else {}
        self.boxes = {f: box for f, box in boxes.items() if box is not None}
        if pairs_per_node is None:
            pairs_per_node = self.pairs_at(collision_configurations)
        models, contact_costs = [], []
        for index, node in enumerate(nodes):
            model, costs = self._node_model(index, node, pairs_per_node[index], *self._between(pairs_per_node, index))
            models.append(model)
            contact_costs.append(costs)
        problem = crocoddyl.ShootingProblem(self.x0, models[:-1], models[-1])
        problem.nthreads = int(self.options.solver.threads)   # Crocoddyl's default is one thread per core
        surfaces = {(j, f): s for j, contacts in enumerate(self.kin.planned.contacts) for f, s in contacts.items()}
        return DynamicProblem(problem=problem, nodes=nodes, model=self.model, state=self.state, actuation=self.actuation,
                              contact_frame_ids=dict(self.contact_ids), x0=self.x0, references=self.references,
                              planned_frame_ids=dict(self.robot.frame_ids), surfaces=surfaces, solver=self.method,
                              **self._pair_fields(pairs_per_node, contact_costs))

    def rebuild(self, dp: DynamicProblem, pairs_per_node) -> DynamicProblem:
        """`dp` with the collision pairs `pairs_per_node`: only the nodes whose pairs change get new
        models (in place, in dp.problem: the same nodes as `build` would make); the rest are kept."""
        contact_costs = list(dp.contact_costs_per_node)
        for index, node in enumerate(self.nodes):
            pairs = tuple(map(tuple, pairs_per_node[index]))
            between = self._between(pairs_per_node, index)
            if pairs == dp.pairs_per_node[index] and between == self._between(dp.pairs_per_node, index):
                continue
            model, contact_costs[index] = self._node_model(index, node, pairs, *between)
            dp.problem.updateModel(index, model)
        return replace(dp, **self._pair_fields(pairs_per_node, contact_costs))

    @staticmethod
    def _pair_fields(pairs_per_node, contact_costs) -> dict:
        pairs = tuple(tuple(map(tuple, p)) for p in pairs_per_node)
        return dict(pairs_per_node=pairs, collision_pairs=sum(len(p) for p in pairs),
                    contact_costs_per_node=tuple(tuple(c) for c in contact_costs))

    def _node_model(self, index: int, node: Node, pairs, between_pairs=(), interval: float = 0.0):
        """The action model of node `index` with barriers on the collision `pairs` (and `between_pairs`
        over the `interval` before it: see _collision), and its contact barriers (owner, name,
        weight) for the warm-up."""
        self._index = index
        refs = {f: self.references[f][index] for f in FRAMES}
        if node.kind == "impulse":
            costs = NodeCosts(self.state, 0)
            new = set(node.contacts) - set(self.kin.planned.contacts[node.segment - 1])
            for frame in sorted(new):   # a sole lands flat where planned; a hand at its point
                residual = (crocoddyl.ResidualModelFramePlacement(self.state, self.contact_ids[frame], self._sole_placement(frame), 0)
                            if frame in FEET else
                            crocoddyl.ResidualModelFrameTranslation(self.state, self.contact_ids[frame], refs[frame], 0))
                self._add(costs, f"land_{frame}", residual, self.w.impulse_track)
            self._regularisation(costs, self.w.posture, self.w.velocity, nu=0)
            total, contact_costs = costs.built()
            model = crocoddyl.ActionModelImpulseFwdDynamics(self.state, self._impulses(node), total, 0.0, 1e-12, True)
            return model, contact_costs
        terminal_node = node.kind == "terminal"
        costs = NodeCosts(self.state, self.nu)
        self._tracking(costs, node, refs, terminal=terminal_node)
        self._limits(costs)
        self._contact_costs(costs, node, forces=not terminal_node)
        if terminal_node:
            self._regularisation(costs, self.w.terminal_posture, self.w.terminal_velocity)
        else:
            self._regularisation(costs, self.w.posture, self.w.velocity)
            self._control(costs)
            self._collision(costs, pairs, between_pairs, interval)
            self._region_barrier(costs, node, index)
        total, contact_costs = costs.built()
        dmodel = crocoddyl.DifferentialActionModelContactFwdDynamics(
            self.state, self.actuation, self._contacts(node), total, self.options.contacts.inverse_damping, True)
        if self.method == "boxfddp":
            dmodel.u_lb, dmodel.u_ub = -self.u_limit, self.u_limit
        model = crocoddyl.IntegratedActionModelEuler(dmodel, node.dt)
        if self.method == "boxfddp" and not terminal_node:
            model.u_lb, model.u_ub = -self.u_limit, self.u_limit
        return model, contact_costs

    def pairs_at(self, configurations, within: float | None = None) -> list[list]:
        """Per node, the (shape index, obstacle index) pairs closer than `within` m (default:
        collision_activation) at the given configurations, skipping a foot on a surface of that obstacle."""
        return self.pairs_within(self.pair_distances(configurations), within)

    def pairs_within(self, distances, within: float | None = None) -> list[list]:
        """Per node, the pairs whose distance in `distances` (from pair_distances) is below `within` m
        (default, and at most: collision_activation)."""
        within = self.options.collision.activation if within is None else within
        if within > self.options.collision.activation:
            raise ValueError("pairs_within: pair_distances is exact only below collision_activation")
        everything = self._every_pair()
        return [[everything[k] for k in np.flatnonzero(d < within)] if d is not None else [] for d in distances]

    def pair_distances(self, configurations) -> list:
        """Per node, the signed distance (m) of every (shape, obstacle) pair at its configuration (a
        lower bound beyond collision_activation), +inf for a foot's shapes on an obstacle whose top
        that foot stands on (the contact, not a collision); None at impulse and terminal nodes and
        without shapes or configurations."""
        nodes = self.nodes
        out = [None for _ in nodes]
        if not self.shapes or configurations is None:
            return out
        everything = self._every_pair()
        probe = distance_residual(self.state, self.nu, self.shapes, self.obstacles, everything)
        shape_of = np.array([i for i, _ in everything])
        obstacle_of = np.array([j for _, j in everything])
        foot_shapes = {f: np.array([s.joint in self._chain_below(self.robot.frame_ids[f]) for s in self.shapes]) for f in FEET}
        # a sole resting on an obstacle's top is the contact, not a collision
        resting = {(j, foot): foot_shapes[foot][shape_of] & self._supports(surface)[obstacle_of]
                   for j, contacts in enumerate(self.kin.planned.contacts) for foot, surface in contacts.items() if foot in FEET}
        data = self.model.createData()
        for index, node in enumerate(nodes):
            if node.kind != "running":
                continue
            pin.forwardKinematics(self.model, data, configurations[index])
            # exact below the largest threshold asked of pairs_within (farther pairs get a lower bound)
            distances = np.asarray(probe.distances(data, self.options.collision.activation))
            for foot in node.contacts:
                if foot in FEET:
                    distances[resting[(node.segment, foot)]] = np.inf
            out[index] = distances
        return out

    def _supports(self, surface) -> np.ndarray:
        """Per scene obstacle, whether `surface` lies on its top (the obstacle reaches the surface's plane)."""
        level = float(surface.point @ surface.normal) - 1e-3
        return np.array([np.max(obs.vertices @ surface.normal) >= level for obs in self.scene.obstacles])

    def _every_pair(self) -> list[tuple[int, int]]:
        return [(i, j) for i in range(len(self.shapes)) for j in range(len(self.obstacles))]

    def _chain_below(self, frame_id: int) -> set[int]:
        """Joints from the foot frame's parent joint back to (excluding) the knee: the foot's own links."""
        joint = self.model.frames[frame_id].parentJoint
        joints = {joint}
        for j in range(1, self.model.njoints):
            k = j
            while k > 0:
                if k == joint:
                    joints.add(j)
                    break
                k = self.model.parents[k]
        return joints


def build_problem(kin_plan, robot, scene, options: DynamicOptions, collision_configurations=None) -> DynamicProblem:
    """The shooting problem (see the module docstring); `collision_configurations` (one q per node)
    choose which collision pairs get a barrier at which knot."""
    return ProblemBuilder(kin_plan, robot, scene, options).build(collision_configurations)
