"""Kinematic quantities the controller needs: sole frames, contact bodies, point Jacobians.

World axes throughout; "drift" is the acceleration a point or frame has when the joint accelerations
are zero (the J̇ v term), from a forward pass with a = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..sequence import FEET, HANDS

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL


def contact_joint(model: pin.Model, robot, frame: str) -> int:
    """The joint whose body touches for planned frame `frame`: for a foot the last joint of the chain
    below its frame (the sole's body), for a hand its frame's joint."""
    joint = model.frames[robot.frame_ids[frame]].parentJoint
    if frame in FEET:
        while len(model.children[joint]) == 1:
            joint = model.children[joint][0]
    return joint


@dataclass(frozen=True, eq=False)
class ControlModel:
    """The robot's model with the plan's armature and one added frame per sole: at the sole patch's
    centre, axes those of the world in the standing pose (z the sole normal). `corners[f]` are the
    sole's force points in that frame (4×3, m)."""

    model: pin.Model
    sole_frame: dict
    corners: dict
    contact_joint: dict
    planned_frame: dict


def control_model(robot, armature: np.ndarray, cop_fraction: float) -> ControlModel:
    model = pin.Model(robot.model)
    values = model.armature.copy()
    values[6:] = armature
    model.armature = values
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q0)
    joints = {f: contact_joint(model, robot, f) for f in FEET + HANDS}
    soles, corners = {}, {}
    for foot in FEET:
        centre = data.oMf[robot.frame_ids[foot]].translation + robot.sole_offset[foot]
        placement = data.oMi[joints[foot]].actInv(pin.SE3(np.eye(3), centre))
        soles[foot] = model.addFrame(pin.Frame(f"sim_sole_{foot}", joints[foot], 0, placement, pin.FrameType.OP_FRAME))
        hx, hy = cop_fraction * np.asarray(robot.sole_half_extents[foot])
        corners[foot] = np.array([[sx * hx, sy * hy, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    return ControlModel(model=model, sole_frame=soles, corners=corners, contact_joint=joints,
                        planned_frame=dict(robot.frame_ids))


def frame_jacobian(model, data, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """(6×nv Jacobian, 6 drift) of a frame in world axes, classical linear acceleration."""
    J = pin.getFrameJacobian(model, data, frame, LWA)
    drift = pin.getFrameClassicalAcceleration(model, data, frame, LWA).vector
    return J, drift


def _cross(a, b) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def point_jacobian(model, data, joint: int, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3×nv Jacobian, 3 drift) of a point fixed in joint `joint`'s frame (`point`, m), world axes."""
    placement = data.oMi[joint]
    J = pin.getJointJacobian(model, data, joint, LOCAL)
    J_point = placement.rotation @ (J[:3] - pin.skew(point) @ J[3:])
    velocity, acceleration = data.v[joint], data.a[joint]
    omega = velocity.angular
    linear = velocity.linear + _cross(omega, point)
    drift = acceleration.linear + _cross(acceleration.angular, point) + _cross(omega, linear)
    return J_point, placement.rotation @ drift


def tangent_basis(normal: np.ndarray) -> np.ndarray:
    """3×3 rotation whose third column is `normal`."""
    normal = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = _cross(helper, normal)
    t1 /= np.linalg.norm(t1)
    return np.column_stack([t1, _cross(normal, t1), normal])
