"""The standing pose (`q0`: soles flat on z = 0, torso upright) and each foot's sole patch, found from
the geometry of the last link below the foot frame."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..spec import Fields
from ..frames import FEET
from .joints import joint_configuration

#: Geometry points within this height (m) of a foot's lowest point form its sole patch.
SOLE_PATCH_TOLERANCE = 2e-3
#: Largest height difference (m) allowed between sole corners, and between the two soles, when standing.
FLAT_TOLERANCE = 1e-3
#: Largest tilt (rad) of the torso frame's z axis from vertical in the standing pose.
UPRIGHT_TOLERANCE = 1e-3


class SolePatch(NamedTuple):
    """A foot's sole in the standing pose: `offset` (m, world axes) from the foot frame to the patch
    centre, `half_extents` (m) its half length (x) and half width (y) in the foot's axes, `height` (m)
    of its plane before the base is lifted."""

    offset: np.ndarray
    half_extents: np.ndarray
    height: float


class StandingPose(NamedTuple):
    """`q` (nq): the standing configuration, base over the origin; `soles` by foot frame."""

    q: np.ndarray
    soles: dict[str, SolePatch]


def standing_pose(where: Fields, model: pin.Model, collision: pin.GeometryModel, visual: pin.GeometryModel,
                  standing: dict[str, float], frame_ids: dict[str, int]) -> StandingPose:
    """q0 (soles flat on z = 0, torso upright, base over the origin) and each foot's sole patch.

    The sole of a foot is the lowest part of the collision geometry (visual if it has none) of the last
    joint below the foot frame: its points within SOLE_PATCH_TOLERANCE of the lowest one, in the pose
    given by `standing` (the profile's `[standing] joints`, table `where`) with the base at the origin;
    the sole plane passes through the lowest point. The base height then puts the lower sole at z = 0
    (the other is within FLAT_TOLERANCE).
    """
    q = joint_configuration(model, {j: v for j, v in standing.items() if model.existJointName(j)})
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for joint, value in standing.items():
        if model.existJointName(joint):
            index = model.joints[model.getJointId(joint)].idx_q
            if not lower[index] <= value <= upper[index]:
                raise where.error("joints", f"{joint} = {value} is outside its limits [{lower[index]:.4f}, {upper[index]:.4f}] rad")
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    soles = {foot: _sole_patch(where, model, collision, visual, data, frame_ids[foot], foot) for foot in FEET}
    heights = {foot: patch.height for foot, patch in soles.items()}
    if abs(heights["LF"] - heights["RF"]) > FLAT_TOLERANCE:
        raise where.error("joints", f"the soles are at different heights when standing (LF {heights['LF']:.4f} m, "
                                    f"RF {heights['RF']:.4f} m): make the legs symmetric")
    q[2] = -min(heights.values())  # the lower sole touches z = 0; nothing goes below
    torso_z = data.oMf[frame_ids["T"]].rotation[:, 2]
    tilt = math.acos(min(1.0, float(torso_z[2])))
    if tilt > UPRIGHT_TOLERANCE:
        raise where.error("joints", f"the torso frame is tilted {math.degrees(tilt):.2f} deg from upright when standing")
    return StandingPose(q, soles)


def sole_joint(model: pin.Model, joint_id: int) -> int:
    """The last joint of the chain below `joint_id` (the body that carries the sole); ValueError naming
    the joint where the chain branches."""
    while len(model.children[joint_id]) > 0:
        if len(model.children[joint_id]) > 1:
            raise ValueError(f"joint {model.names[joint_id]} branches")
        joint_id = model.children[joint_id][0]
    return joint_id


class SoleFrame(NamedTuple):
    """Where a foot's sole is on the moving robot: fixed in the body that carries it."""

    joint: int            # sole_joint of the foot frame's joint
    placement: pin.SE3    # the sole frame in that joint's frame: at the sole centre, world axes at q0


def sole_frames(robot, model: pin.Model) -> dict[str, SoleFrame]:
    """Per foot, its SoleFrame on `model` (the robot's model or a copy with the same joints): the sole
    centre is the foot frame + robot.sole_offset at the standing pose q0."""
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


def _sole_patch(where: Fields, model: pin.Model, collision: pin.GeometryModel, visual: pin.GeometryModel,
                data: pin.Data, frame_id: int, foot: str) -> SolePatch:
    """The sole patch of foot `foot` (frame `frame_id`) at the placements in `data`."""
    try:
        joint_id = sole_joint(model, model.frames[frame_id].parentJoint)
    except ValueError as error:
        raise where.error("joints", f"the {foot} frame is not on a single chain to the sole ({error})") from None
    points = geometry_points(collision, joint_id)
    if len(points) == 0:
        points = geometry_points(visual, joint_id)
    if len(points) == 0:
        raise where.error("joints", f"the {foot} foot (joint {model.names[joint_id]}) has no geometry to find its sole")
    placement = data.oMi[joint_id]
    heights = (points @ placement.rotation.T + placement.translation)[:, 2]
    patch = points[heights < heights.min() + SOLE_PATCH_TOLERANCE]
    low, high = patch[:, :2].min(axis=0), patch[:, :2].max(axis=0)
    centre_local = np.array([*(low + high) / 2.0, patch[:, 2].min()])
    half = (high - low) / 2.0
    corners = np.array([[sx, sy, 0.0] for sx in (-1, 1) for sy in (-1, 1)]) * [*half, 0.0] + centre_local
    corner_heights = (corners @ placement.rotation.T + placement.translation)[:, 2]
    if np.ptp(corner_heights) > FLAT_TOLERANCE:
        raise where.error("joints", f"the {foot} sole is not flat when standing: its corners differ by "
                                    f"{1e3 * np.ptp(corner_heights):.1f} mm in height (adjust the ankle angles)")
    centre = placement.act(centre_local)
    offset = centre - data.oMf[frame_id].translation
    return SolePatch(offset, half, float(centre[2]))


def geometry_points(geometry: pin.GeometryModel, joint_id: int) -> np.ndarray:
    """Surface points (k×3) of the geometry attached to `joint_id`, in that joint's frame: box corners,
    sphere poles, cylinder and capsule rims and tips, mesh vertices."""
    import coal

    clouds = []
    for item in geometry.geometryObjects:
        if item.parentJoint != joint_id:
            continue
        shape = item.geometry
        if isinstance(shape, coal.Box):
            local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * shape.halfSide
        elif isinstance(shape, coal.Sphere):
            local = np.vstack([np.eye(3), -np.eye(3)]) * shape.radius
        elif isinstance(shape, (coal.Cylinder, coal.Capsule)):
            angles = np.linspace(0.0, 2.0 * np.pi, 32, endpoint=False)
            rim = np.c_[shape.radius * np.cos(angles), shape.radius * np.sin(angles)]
            cap = shape.radius if isinstance(shape, coal.Capsule) else 0.0
            local = np.vstack([np.c_[rim, np.full(32, s * shape.halfLength)] for s in (-1, 1)]
                              + [[[0.0, 0.0, s * (shape.halfLength + cap)]] for s in (-1, 1)])
        elif isinstance(shape, coal.ConvexBase):
            local = np.asarray(shape.points(), dtype=float)
        elif hasattr(shape, "vertices") and callable(shape.vertices):
            local = np.asarray(shape.vertices(), dtype=float)
        else:
            continue
        clouds.append(local @ item.placement.rotation.T + item.placement.translation)
    return np.vstack(clouds) if clouds else np.zeros((0, 3))
