"""The sole frame of each foot: the body that touches the ground and the sole centre on it.

A foot frame may sit on an ankle link above the body that carries the sole (G1's and ergoCub's are on
the ankle pitch link, the sole on the roll link below it): that body is the last joint of the chain
below the foot frame's joint (robot loading checks the chain does not branch). The sole frame is fixed
in that body, at the sole centre (foot frame + robot.sole_offset at the standing pose q0), with the
world axes it has at q0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .sequence import FEET


class SoleFrame(NamedTuple):
    joint: int            # the joint of the body that carries the sole
    placement: pin.SE3    # the sole frame in that joint's frame


def sole_joint(model: pin.Model, joint: int) -> int:
    """The last joint of the single chain below `joint`."""
    while len(model.children[joint]) == 1:
        joint = model.children[joint][0]
    return joint


def sole_frames(robot, model: pin.Model) -> dict[str, SoleFrame]:
    """Per foot, its SoleFrame on `model` (the robot's model or a copy with the same joints)."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(robot.q0, dtype=float))
    out = {}
    for foot in FEET:
        fid = robot.frame_ids[foot]
        joint = sole_joint(model, model.frames[fid].parentJoint)
        centre = data.oMf[fid].translation + np.asarray(robot.sole_offset[foot])
        oMi = data.oMi[joint]
        out[foot] = SoleFrame(joint, pin.SE3(oMi.rotation.T, oMi.rotation.T @ (centre - oMi.translation)))
    return out
