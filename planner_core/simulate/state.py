"""Pinocchio ⇄ MuJoCo state layouts.

Pinocchio: q = [base position (world, m), base quaternion (x, y, z, w), joints], v = [base linear
velocity (base frame), base angular velocity (base frame), joint rates]. MuJoCo's free joint: qpos =
[position, quaternion (w, x, y, z)], qvel = [linear velocity in the *world* frame, angular velocity
in the base frame]. The joints are matched by name, so neither side's order is assumed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin


@dataclass(frozen=True, eq=False)
class Layout:
    """Where each actuated joint (Pinocchio order) sits in MuJoCo's qpos, qvel and ctrl."""

    qpos: np.ndarray
    dof: np.ndarray
    actuator: np.ndarray


def layout(model: mujoco.MjModel, joint_names) -> Layout:
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in joint_names]
    actuators = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name) for name in joint_names]
    if min(ids + actuators) < 0:
        raise ValueError("the MuJoCo model lacks a joint or actuator of the robot")
    return Layout(qpos=model.jnt_qposadr[ids].copy(), dof=model.jnt_dofadr[ids].copy(), actuator=np.array(actuators))


def to_mujoco(q: np.ndarray, v: np.ndarray, where: Layout, nq: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    qpos, qvel = np.zeros(nq), np.zeros(nv)
    x, y, z, w = q[3:7]
    qpos[:3], qpos[3:7] = q[:3], [w, x, y, z]
    qpos[where.qpos] = q[7:]
    rotation = pin.Quaternion(np.asarray(q[3:7], dtype=float)).toRotationMatrix()
    qvel[:3], qvel[3:6] = rotation @ v[:3], v[3:6]
    qvel[where.dof] = v[6:]
    return qpos, qvel


def to_pinocchio(qpos: np.ndarray, qvel: np.ndarray, where: Layout) -> tuple[np.ndarray, np.ndarray]:
    w, x, y, z = qpos[3:7]
    quaternion = np.array([x, y, z, w]) / np.linalg.norm(qpos[3:7])
    q = np.concatenate([qpos[:3], quaternion, qpos[where.qpos]])
    rotation = pin.Quaternion(quaternion).toRotationMatrix()
    v = np.concatenate([rotation.T @ qvel[:3], qvel[3:6], qvel[where.dof]])
    return q, v


def torques_to_ctrl(tau: np.ndarray, where: Layout, nu: int) -> np.ndarray:
    ctrl = np.zeros(nu)
    ctrl[where.actuator] = tau
    return ctrl
