"""Inverse kinematics that follows the planned frames' positions: a whole-body configuration per
time, for the dynamic stage's warm start and for drawing the kinematic guide.

Damped Gauss-Newton on Pinocchio frame Jacobians (world-aligned): every planned frame towards its
reference position (weights below; contact frames count three times), torso and feet kept at their
standing orientation, a small pull towards the standing posture, joints clipped to their limits (or
to tighter bounds per call: the dynamic stage's guess keeps inside its barriers' bounds and its
joint speeds below their limits). Each step solves (A^T A + IK_DAMPING I) dq = A^T e for the stacked
weighted rows A and errors e, dq capped at IK_MAX_STEP; at most IK_ITERATIONS steps, fewer once
|dq| < 1e-6. The steps run compiled (_ik.cpp, built by setup.py).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from . import _ik
from .frames import FEET, FRAMES

IK_ITERATIONS = 15
IK_DAMPING = 1e-3
IK_MAX_STEP = 0.2   # rad (or m) per Gauss-Newton step
IK_POSTURE = 1e-2
#: Relative weight of each planned frame's position (knees follow from hip and foot, so they are light).
FRAME_WEIGHTS = {"T": 1.0, "LF": 3.0, "RF": 3.0, "LK": 0.05, "RK": 0.05, "LH": 0.3, "RH": 0.3}
CONTACT_GAIN = 3.0


class FrameFollower:
    """IK for one robot model, kept between calls (cached standing orientations and frame table).

    `model` may be a copy of robot.model with frames appended (the planned frame ids stay valid).
    `extra` adds frames to follow: name -> (model frame id, weight, the planned frame whose contacts
    are its contacts); `follow` then takes references for those names too.
    The Gauss-Newton steps run compiled (_ik.cpp), on a pin.Data of their own per call.
    """

    def __init__(self, robot, model: pin.Model | None = None, q_standing: np.ndarray | None = None,
                 extra: Mapping[str, tuple[int, float, str]] | None = None):
        self.robot = robot
        self.model = robot.model if model is None else model
        data = self.model.createData()
        self.q_standing = np.array(robot.q0 if q_standing is None else q_standing, dtype=float)
        pin.framesForwardKinematics(self.model, data, self.q_standing)
        self.rotations = {f: data.oMf[robot.frame_ids[f]].rotation.copy() for f in ("T", *FEET)}
        self.lower = robot.position_lower
        self.upper = robot.position_upper
        # the compiled kernel's frame table: id, weight, keeps its standing rotation; the rotations side by side
        self.extra = dict(extra or {})
        self.names = FRAMES + tuple(self.extra)
        self.owner = {**{f: f for f in FRAMES}, **{name: owner for name, (_, _, owner) in self.extra.items()}}
        self._frames = np.array([[robot.frame_ids[f], FRAME_WEIGHTS[f], f in self.rotations] for f in FRAMES]
                                + [[fid, weight, False] for fid, weight, _ in self.extra.values()], dtype=float)
        self._rotations = np.hstack([self.rotations.get(f, np.eye(3)) for f in self.names])

    def solve(self, q: np.ndarray, references: Mapping[str, np.ndarray], contacts=(), iterations: int = IK_ITERATIONS,
              bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """The configuration near `q` whose planned frames best reach `references` (world m), its
        joints within `bounds` (lower, upper; rad; default: the joint limits)."""
        one = {f: np.asarray(references[f], dtype=float).reshape(1, 3) for f in FRAMES}
        return self._follow(q, one, [tuple(contacts)], bounds, None, iterations)[0]

    def follow(self, q_start: np.ndarray, references: Mapping[str, np.ndarray], contacts: Sequence = (),
               bounds: tuple[np.ndarray, np.ndarray] | None = None, max_change: np.ndarray | None = None) -> np.ndarray:
        """One configuration per knot (knots × nq): references[f] is (knots × 3); contacts[k] the
        frames in contact at knot k; each knot warm-starts from the previous one. Joints stay within
        `bounds` (default: the limits) and, with `max_change` (knots × joints, rad), within
        max_change[k] of the previous knot's (q_start's for knot 0)."""
        return self._follow(q_start, references, contacts, bounds, max_change, IK_ITERATIONS)

    def _follow(self, q_start, references, contacts, bounds, max_change, iterations: int) -> np.ndarray:
        count = len(references[FRAMES[0]])
        targets = np.hstack([np.asarray(references[f], dtype=float).reshape(count, 3) for f in self.names])
        in_contact = np.array([[self.owner[f] in (contacts[k] if len(contacts) else ()) for f in self.names]
                               for k in range(count)], dtype=float)
        lower, upper = (self.lower, self.upper) if bounds is None else bounds
        joints = self.model.nv - 6
        change = np.full((count, joints), np.inf) if max_change is None else np.array(max_change, dtype=float)
        # np.array copies: the Eigen conversion takes only writeable arrays (the robot's bounds are frozen),
        # and gives back a column-major matrix (flat for one knot) whose rows Pinocchio's bindings refuse
        return np.ascontiguousarray(_ik.follow(self.model, self._frames, self._rotations, targets, in_contact, np.array(q_start, dtype=float),
                          self.q_standing, np.array(lower, dtype=float), np.array(upper, dtype=float), change,
                          int(iterations), IK_DAMPING, IK_MAX_STEP, IK_POSTURE, CONTACT_GAIN)).reshape(count, self.model.nq)


def guide_configuration(follower: FrameFollower, plan, t: float, q_guess: np.ndarray, iterations: int = IK_ITERATIONS) -> np.ndarray:
    """A whole-body configuration for the kinematic guide `plan` at time t (s): IK on every
    frame's Bézier position, warm-started from `q_guess`, contacts of the segment holding t."""
    references = {f: plan.trajectories[f].position([t])[0] for f in FRAMES}
    segment = int(np.clip(np.searchsorted(plan.sequence.times, t, side="right") - 1, 0, len(plan.sequence.segments) - 1))
    return follower.solve(q_guess, references, plan.planned.contacts[segment], iterations)
