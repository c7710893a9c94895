"""Inverse kinematics that follows the planned frames' positions: a whole-body configuration per
time, for the dynamic stage's warm start and for drawing the kinematic guide.

Damped Gauss-Newton on Pinocchio frame Jacobians (world-aligned): every planned frame towards its
reference position (weights below; contact frames count three times), torso and feet kept at their
standing orientation, a small pull towards the standing posture, joints clipped to their limits (or
to tighter bounds per call: the dynamic stage's guess keeps inside its barriers' bounds and its
joint speeds below their limits).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from .sequence import FEET, FRAMES

IK_ITERATIONS = 15
IK_DAMPING = 1e-3
IK_MAX_STEP = 0.2   # rad (or m) per Gauss-Newton step
IK_POSTURE = 1e-2
#: Relative weight of each planned frame's position (knees follow from hip and foot, so they are light).
FRAME_WEIGHTS = {"T": 1.0, "LF": 3.0, "RF": 3.0, "LK": 0.05, "RK": 0.05, "LH": 0.3, "RH": 0.3}
CONTACT_GAIN = 3.0


class FrameFollower:
    """IK for one robot model, kept between calls (warm starts, cached standing orientations).

    `model` may be a copy of robot.model with frames appended (the planned frame ids stay valid).
    Create one per thread: it owns its pin.Data.
    """

    def __init__(self, robot, model: pin.Model | None = None, q_standing: np.ndarray | None = None):
        self.robot = robot
        self.model = robot.model if model is None else model
        self.data = self.model.createData()
        self.q_standing = np.array(robot.q0 if q_standing is None else q_standing, dtype=float)
        pin.framesForwardKinematics(self.model, self.data, self.q_standing)
        self.rotations = {f: self.data.oMf[robot.frame_ids[f]].rotation.copy() for f in ("T", *FEET)}
        self.lower = robot.position_lower
        self.upper = robot.position_upper
        self.posture_rows = IK_POSTURE * np.eye(self.model.nv)
        self.damping = IK_DAMPING * np.eye(self.model.nv)

    def solve(self, q: np.ndarray, references: Mapping[str, np.ndarray], contacts=(), iterations: int = IK_ITERATIONS,
              bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """The configuration near `q` whose planned frames best reach `references` (world m), its
        joints within `bounds` (lower, upper; rad; default: the joint limits)."""
        model, data, robot = self.model, self.data, self.robot
        lower, upper = (self.lower, self.upper) if bounds is None else bounds
        q = np.array(q, dtype=float)
        for _ in range(iterations):
            pin.computeJointJacobians(model, data, q)     # also the joint placements
            pin.updateFramePlacements(model, data)
            rows, errors = [], []
            for frame in FRAMES:
                fid = robot.frame_ids[frame]
                J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
                w = FRAME_WEIGHTS[frame] * (CONTACT_GAIN if frame in contacts else 1.0)
                rows.append(w * J[:3])
                errors.append(w * (np.asarray(references[frame]) - data.oMf[fid].translation))
                if frame in self.rotations:
                    R = data.oMf[fid].rotation
                    rows.append(w * J[3:])
                    errors.append(w * (R @ pin.log3(R.T @ self.rotations[frame])))
            rows.append(self.posture_rows)
            errors.append(IK_POSTURE * pin.difference(model, q, self.q_standing))
            A = np.vstack(rows)
            e = np.concatenate(errors)
            dq = np.linalg.solve(A.T @ A + self.damping, A.T @ e)
            step = np.linalg.norm(dq)
            if step > IK_MAX_STEP:
                dq *= IK_MAX_STEP / step
            q = pin.integrate(model, q, dq)
            q[7:] = np.clip(q[7:], lower, upper)
            if np.linalg.norm(dq) < 1e-6:
                break
        return q

    def follow(self, q_start: np.ndarray, references: Mapping[str, np.ndarray], contacts: Sequence = (),
               bounds: tuple[np.ndarray, np.ndarray] | None = None, max_change: np.ndarray | None = None) -> np.ndarray:
        """One configuration per knot (knots × nq): references[f] is (knots × 3); contacts[k] the
        frames in contact at knot k; each knot warm-starts from the previous one. Joints stay within
        `bounds` (default: the limits) and, with `max_change` (knots × joints, rad), within
        max_change[k] of the previous knot's (q_start's for knot 0)."""
        count = len(next(iter(references.values())))
        out = np.zeros((count, self.model.nq))
        q = np.array(q_start, dtype=float)
        lower, upper = (self.lower, self.upper) if bounds is None else bounds
        for k in range(count):
            near = (lower, upper)
            if max_change is not None:   # never empty: q lies within the bounds already
                near = (np.maximum(lower, q[7:] - max_change[k]), np.minimum(upper, q[7:] + max_change[k]))
            q = self.solve(q, {f: references[f][k] for f in FRAMES}, contacts[k] if len(contacts) else (), bounds=near)
            out[k] = q
        return out


def guide_configuration(follower: FrameFollower, plan, t: float, q_guess: np.ndarray, iterations: int = IK_ITERATIONS) -> np.ndarray:
    """A whole-body configuration for the kinematic guide `plan` at time t (s): IK on every
    frame's Bézier position, warm-started from `q_guess`, contacts of the segment holding t."""
    references = {f: plan.trajectories[f].position([t])[0] for f in FRAMES}
    segment = int(np.clip(np.searchsorted(plan.sequence.times, t, side="right") - 1, 0, len(plan.sequence.segments) - 1))
    return follower.solve(q_guess, references, plan.planned.contacts[segment], iterations)
