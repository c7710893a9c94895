"""Initial guesses of the dynamic stage.

static: the paper's: every state is the standing pose at rest, every control the torques that hold it
        against gravity with the node's contacts (Crocoddyl's quasiStatic).
ik:     every node's configuration solves the inverse kinematics of the Bézier references at its time
        (damped Gauss-Newton with Pinocchio, warm-started from the previous node; feet flat, torso
        upright, a small pull towards the standing posture); velocities from finite differences
        consistent with the symplectic Euler integrator (v_{k+1} = (q_{k+1} ⊖ q_k) / dt_k); controls
        quasi-static at each state.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..sequence import FEET, FRAMES

IK_ITERATIONS = 15
IK_DAMPING = 1e-3
IK_MAX_STEP = 0.2   # rad (or m) per Gauss-Newton step
IK_POSTURE = 1e-2


def ik_configurations(dp, robot) -> np.ndarray:
    """One configuration per node (len(nodes) × nq) following the references (see the module docstring)."""
    model = dp.model
    data = model.createData()
    nq, nv = model.nq, model.nv
    q = dp.x0[:nq].copy()
    q_posture = dp.x0[:nq].copy()
    pin.framesForwardKinematics(model, data, q)
    rotations = {f: data.oMf[robot.frame_ids[f]].rotation.copy() for f in ("T", *FEET)}
    weights = {"T": 1.0, "LF": 3.0, "RF": 3.0, "LK": 0.05, "RK": 0.05, "LH": 0.3, "RH": 0.3}
    lower = np.concatenate([np.full(7, -np.inf), robot.position_lower])
    upper = np.concatenate([np.full(7, np.inf), robot.position_upper])
    out = np.zeros((len(dp.nodes), nq))
    for index, node in enumerate(dp.nodes):
        for _ in range(IK_ITERATIONS):
            pin.forwardKinematics(model, data, q)
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            rows, errors = [], []
            for frame in FRAMES:
                fid = robot.frame_ids[frame]
                J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
                w = weights[frame] * (3.0 if frame in node.contacts else 1.0)
                rows.append(w * J[:3])
                errors.append(w * (dp.references[frame][index] - data.oMf[fid].translation))
                if frame in rotations:
                    R = data.oMf[fid].rotation
                    rows.append(w * J[3:])
                    errors.append(w * (R @ pin.log3(R.T @ rotations[frame])))
            dq_posture = pin.difference(model, q, q_posture)
            rows.append(IK_POSTURE * np.eye(nv))
            errors.append(IK_POSTURE * dq_posture)
            A = np.vstack(rows)
            e = np.concatenate(errors)
            dq = np.linalg.solve(A.T @ A + IK_DAMPING * np.eye(nv), A.T @ e)
            step = np.linalg.norm(dq)
            if step > IK_MAX_STEP:
                dq *= IK_MAX_STEP / step
            q = pin.integrate(model, q, dq)
            q[7:] = np.clip(q[7:], lower[7:], upper[7:])
            if np.linalg.norm(dq) < 1e-6:
                break
        out[index] = q
    return out


def states_from_configurations(dp, configurations: np.ndarray) -> list[np.ndarray]:
    """States (q, v) per node with v from the Euler-consistent finite differences; rest at impulses'
    far side, zero at the start and the end."""
    model = dp.model
    nv = model.nv
    xs = []
    for index, node in enumerate(dp.nodes):
        v = np.zeros(nv)
        if 0 < index < len(dp.nodes) - 1:
            previous = dp.nodes[index - 1]
            if previous.kind == "running" and previous.dt > 0:
                v = pin.difference(model, configurations[index - 1], configurations[index]) / previous.dt
        xs.append(np.concatenate([configurations[index], v]))
    xs[0] = dp.x0.copy()
    xs[-1][model.nq:] = 0.0
    return xs


def static_guess(dp) -> tuple[list[np.ndarray], list[np.ndarray]]:
    xs = [dp.x0.copy() for _ in range(len(dp.nodes))]
    us = list(dp.problem.quasiStatic(xs[:-1]))
    return xs, us


def ik_guess(dp, robot, configurations: np.ndarray | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    configurations = ik_configurations(dp, robot) if configurations is None else configurations
    xs = states_from_configurations(dp, configurations)
    us = list(dp.problem.quasiStatic(xs[:-1]))
    return xs, us
