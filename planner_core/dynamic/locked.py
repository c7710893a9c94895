"""The plan on the robot's full model when the solve held some joints (DynamicOptions.model.locked_joints).

The problem is built on `robot.with_locked_joints(...)`: the locked joints stay at their standing value,
at rest. Putting them back changes no motion. It adds their holding torques: Pinocchio's RNEA on the full
model at (q, v, a), minus the contact wrenches mapped by the frame Jacobians. The locked joints have
v = a = 0 there, so their entries are the torques that keep them still. Those are checked against
their limits like every other joint's (report, planner_core.verify_dynamic).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..frames import FEET, HANDS


def kept_joints(robot, planning) -> np.ndarray:
    """Indices into robot.joint_names of the joints `planning` (the reduced robot) keeps, in its order."""
    index = {name: i for i, name in enumerate(robot.joint_names)}
    return np.array([index[name] for name in planning.joint_names], dtype=int)


def full_joint_values(robot, planning, values: np.ndarray, fill: float) -> np.ndarray:
    """A per-joint vector of `planning` (its joint order) as one of `robot`, `fill` at the locked joints."""
    out = np.full(len(robot.joint_names), float(fill))
    out[kept_joints(robot, planning)] = values
    return out


def full_knots(robot, planning, q, v, a, tau, forces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, v, tau) per knot on `robot` from those on `planning`, given the accelerations `a` (K × nv of
    planning) and the contact wrenches (world axes, about the planned frame: see DynamicPlan)."""
    if planning is robot:
        return q, v, tau
    model = robot.model
    kept = kept_joints(robot, planning)
    locked = np.setdiff1d(np.arange(len(robot.joint_names)), kept)
    count = len(q)
    q_full = np.tile(np.asarray(robot.q0), (count, 1))
    q_full[:, :7] = q[:, :7]
    q_full[:, 7 + kept] = q[:, 7:]
    v_full, a_full = np.zeros((count, model.nv)), np.zeros((count, model.nv))
    for full, reduced in ((v_full, v), (a_full, a)):
        full[:, :6] = reduced[:, :6]
        full[:, 6 + kept] = reduced[:, 6:]
    tau_full = np.zeros((count, len(robot.joint_names)))
    tau_full[:, kept] = tau
    data = model.createData()
    for k in range(count):
        generalized = pin.rnea(model, data, q_full[k], v_full[k], a_full[k]).copy()
        pin.computeJointJacobians(model, data, q_full[k])
        pin.updateFramePlacements(model, data)
        for frame in FEET + HANDS:
            wrench = forces[frame][k]
            jacobian = pin.getFrameJacobian(model, data, robot.contact_frame_id(frame), pin.LOCAL_WORLD_ALIGNED)
            generalized -= jacobian[: len(wrench)].T @ wrench
        tau_full[k, locked] = generalized[6 + locked]
    return q_full, v_full, tau_full
