"""From the solver's (xs, us) to a DynamicPlan: knots, contact wrenches, and the report's numbers."""

from __future__ import annotations

from types import MappingProxyType

import numpy as np
import pinocchio as pin

from ..knots import along
from ..sequence import FEET, FRAMES, HANDS
from ..collision_shapes import obstacle_shapes
from .collision import distance_residual
from .result import ContactSpan, DynamicPlan, DynamicReport, FrameTracking

GRAVITY = 9.81


def contact_spans(kin_plan, options) -> tuple[ContactSpan, ...]:
    """One span per run of consecutive segments in which a frame touches the same surface."""
    times = kin_plan.sequence.times
    spans = []
    for frame in FEET + HANDS:
        current = None
        for j, contacts in enumerate(kin_plan.planned.contacts):
            surface = contacts.get(frame)
            if current is not None and (surface is None or surface.name != current[1].name):
                spans.append((frame, current[0], float(times[j]), current[1]))
                current = None
            if surface is not None and current is None:
                current = (float(times[j]), surface)
        if current is not None:
            spans.append((frame, current[0], float(times[-1]), current[1]))
    return tuple(
        ContactSpan(frame=f, t0=t0, t1=t1, surface=s.name, point=tuple(float(x) for x in s.point),
                    normal=tuple(float(x) for x in s.normal), mu=options.contacts.mu(s.name))
        for f, t0, t1, s in sorted(spans, key=lambda item: (item[1], item[0]))
    )


def knots_from_solution(dp, xs, us):
    """(knot node indices, t, q, v, a, tau, forces per planned frame, impulse velocity jumps); a is each
    knot's acceleration (the Euler step's: v_{k+1} = v_k + a_k dt_k)."""
    problem = dp.problem
    problem.calc(xs, us)
    model, nq, nv = dp.model, dp.model.nq, dp.model.nv
    data = model.createData()
    nodes = dp.nodes
    indices = [i for i, n in enumerate(nodes) if n.kind != "impulse"]
    K = len(indices)
    t = np.array([nodes[i].t for i in indices])
    q = np.array([xs[i][:nq] for i in indices])
    v = np.array([xs[i][nq:] for i in indices])
    tau = np.zeros((K, dp.actuation.nu))
    a = np.zeros((K, nv))
    forces = {f: np.zeros((K, 6 if f in FEET else 3)) for f in FEET + HANDS}
    jumps = [float(np.abs(xs[i + 1][nq:] - xs[i][nq:]).max()) for i, n in enumerate(nodes) if n.kind == "impulse"]
    terminal = problem.terminalModel
    terminal_data = terminal.createData()
    for k, i in enumerate(indices):
        node = nodes[i]
        if node.kind == "terminal":
            # no step leaves the last knot: it keeps the last applied torque (inside the box), with the
            # contact forces that torque produces at the final state
            u = np.asarray(us[i - 1]).copy()
            terminal.calc(terminal_data, xs[i], u)
            differential = terminal_data.differential
        else:
            u = us[i]
            differential = problem.runningDatas[i].differential
        tau[k] = u
        a[k] = differential.xout
        pin.framesForwardKinematics(model, data, q[k])
        contact_datas = differential.multibody.contacts.contacts.todict()
        for frame in node.contacts:
            wrench = np.asarray(contact_datas[f"contact_{frame}"].f.vector if frame in FEET
                                else contact_datas[f"contact_{frame}"].f.linear).copy()
            if frame in FEET:
                lever = data.oMf[dp.contact_frame_ids[frame]].translation - data.oMf[_planned_id(dp, frame)].translation
                wrench[3:] = wrench[3:] + np.cross(lever, wrench[:3])
                forces[frame][k] = wrench
            else:
                forces[frame][k] = wrench[:3]
    return indices, t, q, v, a, tau, forces, jumps


def _planned_id(dp, frame):
    return dp.planned_frame_ids[frame]


def joint_numbers(robot, q, v, tau) -> dict:
    """The report's per-joint numbers: torque ratios to the limits, joint-limit violation (rad), speed
    ratio to the limits, from the knots on `robot`'s model."""
    ratio = np.abs(tau) / np.asarray(robot.torque_limit)
    joints = q[:, 7:]
    return dict(
        max_torque_ratio=float(ratio.max()),
        torque_ratio=MappingProxyType({name: float(r) for name, r in zip(robot.joint_names, ratio.max(axis=0))}),
        max_joint_limit_violation_rad=float(np.max(np.maximum(0.0, np.maximum(robot.position_lower - joints,
                                                                               joints - robot.position_upper)))),
        max_velocity_ratio=float(np.max(np.abs(v[:, 6:]) / np.asarray(robot.velocity_limit))),
    )


def measure(dp, kin_plan, robot, scene, shapes, t, q, v, forces, jumps, spans):
    """The report's frame, contact and clearance numbers (not the solver's, nor joint_numbers), from
    the knots on `robot`, the robot the problem `dp` was built for, whose collision shapes are `shapes`."""
    model = dp.model
    data = model.createData()
    weight = robot.mass * GRAVITY
    friction, cop, slip = 0.0, 0.0, 0.0
    positions = {f: np.zeros((len(t), 3)) for f in FRAMES}
    sole_positions = {f: np.zeros((len(t), 3)) for f in FEET}
    rotations = {f: [] for f in FEET}
    speeds = {f: np.zeros(len(t)) for f in FEET + HANDS}
    for k in range(len(t)):
        pin.forwardKinematics(model, data, q[k], v[k])
        pin.updateFramePlacements(model, data)
        for f in FRAMES:
            positions[f][k] = data.oMf[robot.frame_ids[f]].translation
        for f in FEET + HANDS:
            fid = dp.contact_frame_ids[f]
            if f in FEET:
                sole_positions[f][k] = data.oMf[fid].translation
                rotations[f].append(data.oMf[fid].rotation.copy())
            speeds[f][k] = np.linalg.norm(pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear)
    for span in spans:
        mask = (t >= span.t0 - 1e-9) & (t <= span.t1 + 1e-9)
        normal = np.asarray(span.normal)
        f = forces[span.frame][mask]
        fn = f[:, :3] @ normal
        ft = np.linalg.norm(f[:, :3] - fn[:, None] * normal, axis=1)
        friction = max(friction, float(np.max(np.maximum(0.0, np.maximum(ft - span.mu * fn, -fn))) / weight))
        # slip: knots in [t0, t1), and t1 only when the contact lasts to the end (at t1 the frame lifts off)
        inner = (t >= span.t0 - 1e-9) & ((t < span.t1 - 1e-9) | (span.t1 >= t[-1] - 1e-9))
        if np.any(inner):
            slip = max(slip, float(np.max(speeds[span.frame][inner])))
        if span.frame in FEET:
            half = np.asarray(robot.sole_half_extents[span.frame])
            for k in np.nonzero(mask)[0]:
                wrench = forces[span.frame][k]
                if wrench[:3] @ normal <= 1e-9:
                    continue
                lever = sole_positions[span.frame][k] - positions[span.frame][k]
                moment = wrench[3:] - np.cross(lever, wrench[:3])      # about the sole centre
                R = rotations[span.frame][k]
                f_local, m_local = R.T @ wrench[:3], R.T @ moment
                cop_xy = np.array([-m_local[1], m_local[0]]) / f_local[2]
                cop = max(cop, float(np.linalg.norm(np.maximum(0.0, np.abs(cop_xy) - half))))
    tracking = {}
    for f in FRAMES:
        reference = kin_plan.trajectories[f].position(t)
        error = np.linalg.norm(positions[f] - reference, axis=1)
        roles = [("contact" if f in kin_plan.planned.contacts[j] else s.role(f)) for j, s in enumerate(kin_plan.sequence.segments)]
        tracking[f] = FrameTracking(rms=float(np.sqrt(np.mean(error**2))), max=float(error.max()), role=max(set(roles), key=roles.count))
    target_errors = []
    times = kin_plan.sequence.times
    for j, segment in enumerate(kin_plan.sequence.segments):
        for f in FEET + HANDS:
            later_contact = any(f in c for c in kin_plan.planned.contacts[j + 1:j + 2]) or (f in FEET and j == len(times) - 2)
            if segment.role(f) == "motion" and later_contact:
                k = int(np.argmin(np.abs(t - times[j + 1])))
                target = kin_plan.trajectories[f].position(times[j + 1])[0]
                target_errors.append((j, f, float(np.linalg.norm(positions[f][k] - target))))
    clearance, pair = min_clearance(dp, shapes, scene, t, q)
    past, both = ends_past(kin_plan, robot, scene, q[-1], positions, forces, spans, t)
    return dict(
        max_friction_violation=friction, max_cop_violation_m=cop, max_contact_speed=slip,
        max_impulse_velocity_jump=float(max(jumps, default=0.0)),
        tracking=MappingProxyType(tracking), target_errors=tuple(target_errors),
        max_target_error=float(max((e for _, _, e in target_errors), default=0.0)),
        min_clearance_m=clearance, min_clearance_pair=pair, ends_past_obstacles=past, ends_on_both_feet=both,
    )


def min_clearance(dp, shapes, scene, t, q) -> tuple[float, str]:
    """Smallest signed distance (m) between the robot's collision shapes and the obstacles at all
    knots and between them (knots.along), and its pair (coal, through the compiled residual's every-pair distances: exact below the
    best so far, which is all the minimum needs)."""
    if not scene.obstacles or not shapes:
        return float("inf"), ""
    obstacles = obstacle_shapes(scene)
    pairs = [(i, j) for i in range(len(shapes)) for j in range(len(obstacles))]
    probe = distance_residual(dp.state, dp.actuation.nu, shapes, obstacles, pairs)
    data = dp.model.createData()
    best, pair = float("inf"), ""
    for _, configuration in along(dp.model, t, q):
        pin.forwardKinematics(dp.model, data, configuration)
        distances = np.asarray(probe.distances(data, best))   # exact wherever it can beat the best so far
        k = int(np.argmin(distances))
        if distances[k] < best:
            best, pair = float(distances[k]), f"{shapes[pairs[k][0]].name}/{obstacles[pairs[k][1]][0]}"
    return best, pair


def ends_past(kin_plan, robot, scene, q_end, positions, forces, spans, t) -> tuple[bool, bool]:
    """(base and both soles beyond every obstacle the torso's path crosses in x, both feet bearing load)."""
    x_start = float(kin_plan.planned.start["T"][0])
    x_end = float(kin_plan.trajectories["T"].position(kin_plan.duration)[0][0])
    crossed = [o for o in scene.obstacles if min(x_start, x_end) < o.vertices[:, 0].max() and o.vertices[:, 0].min() < max(x_start, x_end)]
    beyond = max((o.vertices[:, 0].max() for o in crossed), default=-np.inf)
    past = bool(q_end[0] > beyond and all(positions[f][-1][0] > beyond for f in FEET)) if x_end >= x_start else True
    on_feet = all(any(s.frame == f and s.t1 >= t[-1] - 1e-9 for s in spans) and forces[f][-1][2] > 0.0 for f in FEET)
    return past, bool(on_feet)
