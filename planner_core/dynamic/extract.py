"""From the solver's (xs, us) to a DynamicPlan's knots and contact wrenches, and the report's figures
from those knots (planner_core.motion_metrics: the functions verify_dynamic checks)."""

from __future__ import annotations

from types import MappingProxyType
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .. import motion_metrics as metrics
from ..frames import FEET, FRAMES, HANDS
from .result import ContactSpan, FrameTracking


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


class SolutionKnots(NamedTuple):
    """The solution at every running and the terminal node, on the problem's robot."""

    t: np.ndarray          # s
    q: np.ndarray          # K × nq
    v: np.ndarray          # K × nv
    a: np.ndarray          # K × nv: each knot's acceleration (the Euler step's: v_{k+1} = v_k + a_k dt_k)
    tau: np.ndarray        # K × nu
    forces: dict           # planned frame -> K × 6 (feet) or K × 3 (hands): see DynamicPlan


def knots_from_solution(dp, xs, us) -> SolutionKnots:
    """The knots of the solution (xs, us) of `dp` (see SolutionKnots)."""
    problem = dp.problem
    problem.calc(xs, us)
    model, nq = dp.model, dp.model.nq
    data = model.createData()
    nodes = dp.nodes
    indices = [i for i, n in enumerate(nodes) if n.kind != "impulse"]
    K = len(indices)
    q = np.array([xs[i][:nq] for i in indices])
    tau, a = np.zeros((K, dp.actuation.nu)), np.zeros((K, model.nv))
    forces = {f: np.zeros((K, 6 if f in FEET else 3)) for f in FEET + HANDS}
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
        tau[k], a[k] = u, differential.xout
        pin.framesForwardKinematics(model, data, q[k])
        contact_datas = differential.multibody.contacts.contacts.todict()
        for frame in node.contacts:
            force = contact_datas[f"contact_{frame}"].f
            if frame in FEET:   # about the sole centre: move it to the planned frame's origin
                wrench = np.asarray(force.vector).copy()
                lever = data.oMf[dp.contact_frame_ids[frame]].translation - data.oMf[dp.planned_frame_ids[frame]].translation
                wrench[3:] = wrench[3:] + np.cross(lever, wrench[:3])
                forces[frame][k] = wrench
            else:
                forces[frame][k] = np.asarray(force.linear).copy()[:3]
    return SolutionKnots(np.array([nodes[i].t for i in indices]), q, np.array([xs[i][nq:] for i in indices]), a, tau, forces)


def tracking(kin_plan, robot, knots: metrics.PlanKnots) -> dict[str, FrameTracking]:
    """Per planned frame, its distance (m) from its Bézier reference over the knots."""
    model = robot.model
    data = model.createData()
    positions = {f: np.zeros((len(knots.t), 3)) for f in FRAMES}
    for k, q in enumerate(knots.q):
        pin.framesForwardKinematics(model, data, q)
        for f in FRAMES:
            positions[f][k] = data.oMf[robot.frame_ids[f]].translation
    out = {}
    for f in FRAMES:
        error = np.linalg.norm(positions[f] - kin_plan.trajectories[f].position(knots.t), axis=1)
        roles = [("contact" if f in kin_plan.planned.contacts[j] else s.role(f)) for j, s in enumerate(kin_plan.sequence.segments)]
        out[f] = FrameTracking(rms=float(np.sqrt(np.mean(error**2))), max=float(error.max()), role=max(set(roles), key=roles.count))
    return out


def report_figures(kin_plan, robot, scene, knots: metrics.PlanKnots, clearance: metrics.Clearance) -> dict:
    """The report's figures (DynamicReport fields) from the plan's knots on the robot's full model;
    `clearance` is motion_metrics.min_clearance's (see plan_dynamic)."""
    model = robot.model
    contact = metrics.contact_figures(knots, robot, model)
    joints = metrics.joint_figures(robot, knots.q, knots.v, knots.tau)
    segment_ending = {float(t): j for j, t in enumerate(kin_plan.sequence.times[1:])}
    targets = [(segment_ending[e.time], e.frame, e.error)
               for e in metrics.target_errors(robot, model, knots, metrics.contact_targets(kin_plan))]
    past, both = metrics.ends_past(robot, scene, model, knots)
    return dict(
        max_torque_ratio=joints.max_torque_ratio,
        torque_ratio=MappingProxyType({name: float(r) for name, r in zip(robot.joint_names, joints.torque_ratio)}),
        max_joint_limit_violation_rad=joints.joint_limit_violation, max_velocity_ratio=joints.velocity_ratio,
        max_friction_violation=contact.friction, max_cop_violation_m=contact.cop, max_contact_speed=contact.slip,
        max_impulse_velocity_jump=float(max(metrics.impulse_jumps(knots), default=0.0)),
        tracking=MappingProxyType(tracking(kin_plan, robot, knots)), target_errors=tuple(targets),
        max_target_error=float(max((e for _, _, e in targets), default=0.0)),
        min_clearance_m=clearance.distance, min_clearance_pair=clearance.where, ends_past_obstacles=past, ends_on_both_feet=both,
    )
