"""What the shooting problem is built from, computed once per solver: the nodes, the model with a sole
frame per foot, the start state, every frame's reference per node, the limits' bounds, the collision
shapes and the region boxes. Cheap (what the IK guess needs); the Crocoddyl models are made from it
by problem.build.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping, NamedTuple

import crocoddyl
import numpy as np
import pinocchio as pin

from ..frames import FEET, FRAMES, HANDS
from ..robot.soles import sole_frames
from ..collision_shapes import obstacle_shapes, robot_shapes
from .nodes import Node, build_nodes
from .options import DynamicOptions
from .region_boxes import frame_boxes

SOLE_FRAME = "mcplan_sole_{}"


class JointBounds(NamedTuple):
    """The joint-limit barrier's bounds: positions (rad) and speeds (rad/s) per actuated joint."""

    lower: np.ndarray
    upper: np.ndarray
    speed: np.ndarray


@dataclass(frozen=True, eq=False)
class ProblemLayout:
    """Everything but the Crocoddyl action models (see the module docstring)."""

    kin: object                       # the KinematicPlan
    robot: object                     # the robot the problem is built for (locked joints removed)
    scene: object
    options: DynamicOptions
    method: str                       # "boxfddp" (torque box) or "fddp" (torque barrier)
    model: pin.Model                  # the robot's model plus one sole frame per foot
    contact_ids: Mapping[str, int]    # planned frame -> model frame id of its contact point
    state: crocoddyl.StateMultibody
    actuation: crocoddyl.ActuationModelFloatingBase
    x0: np.ndarray                    # standing at the start, at rest
    nodes: tuple[Node, ...]
    references: Mapping[str, np.ndarray]      # planned frame -> (len(nodes) × 3) Bézier positions (m)
    rotation0: Mapping[str, np.ndarray]       # T, LF, RF: frame rotations standing at the start
    sole_rotation0: Mapping[str, np.ndarray]  # foot -> sole frame rotation standing at the start
    sole_offset: Mapping[str, np.ndarray]     # foot -> sole centre minus foot frame, standing (m, world)
    u_limit: np.ndarray                       # torque bounds (N·m)
    joint_bounds: JointBounds
    shapes: tuple                             # the robot's collision shapes (collision.robot_shapes)
    obstacles: tuple                          # (name, coal.Convex) per obstacle
    boxes: Mapping[str, tuple[np.ndarray, np.ndarray]]   # frame -> (lo, hi) per node, inside its regions
    surface_rotations: Mapping[tuple, np.ndarray]        # surface normal -> surface_rotation at the start's yaw
    weight_scale: float                       # 1 / (m g)²: force residuals relative to body weight
    #: hand with a contact patch -> (len(nodes) × 3 × 3) the patch frame's reference rotation at the
    #: nodes where it holds (initial.with_patch_rotations; identity elsewhere)
    patch_rotations: Mapping[str, np.ndarray] = field(default_factory=lambda: MappingProxyType({}))

    @property
    def nu(self) -> int:
        return self.actuation.nu


def make_layout(kin_plan, robot, scene, options: DynamicOptions, method: str, shapes=None) -> ProblemLayout:
    """The layout for `method` ("boxfddp" or "fddp"); `shapes`: the robot's collision shapes, when
    already built (collision.robot_shapes)."""
    model, contact_ids = model_with_soles(robot, options.model.armature)
    state = crocoddyl.StateMultibody(model)
    start = kin_plan.sequence.start_in(scene)
    x0 = np.concatenate([robot.standing_configuration(start), np.zeros(model.nv)])
    data = model.createData()
    pin.framesForwardKinematics(model, data, x0[: model.nq])
    nodes = build_nodes(kin_plan, options)
    times = np.array([n.t for n in nodes])
    if not (options.collision.enabled and scene.obstacles):
        shapes = ()
    shapes = robot_shapes(robot) if shapes is None else tuple(shapes)
    boxes = {f: frame_boxes(kin_plan, f, times) for f in FRAMES} if options.collision.region_barrier and scene.obstacles else {}
    normals = {tuple(np.asarray(s.normal, dtype=float)) for contacts in kin_plan.planned.contacts for s in contacts.values()}
    standing = x0[7: model.nq]
    margin = options.limits.joint_margin
    return ProblemLayout(
        kin=kin_plan, robot=robot, scene=scene, options=options, method=method, model=model,
        contact_ids=MappingProxyType(contact_ids), state=state, actuation=crocoddyl.ActuationModelFloatingBase(state),
        x0=x0, nodes=nodes, references=MappingProxyType({f: kin_plan.trajectories[f].position(times) for f in FRAMES}),
        rotation0=MappingProxyType({f: data.oMf[robot.frame_ids[f]].rotation.copy() for f in ("T", "LF", "RF")}),
        sole_rotation0=MappingProxyType({f: data.oMf[contact_ids[f]].rotation.copy() for f in FEET}),
        sole_offset=MappingProxyType({f: data.oMf[contact_ids[f]].translation - data.oMf[robot.frame_ids[f]].translation
                                      for f in FEET}),
        u_limit=options.limits.torque_fraction * np.asarray(robot.torque_limit, dtype=float),
        # joint_margin inside the limits, but never excluding the standing pose (Valkyrie stands with its neck at a limit)
        joint_bounds=JointBounds(np.minimum(robot.position_lower + margin, standing), np.maximum(robot.position_upper - margin, standing),
                                 options.limits.velocity_fraction * np.asarray(robot.velocity_limit)),
        shapes=shapes, obstacles=obstacle_shapes(scene) if shapes else (),
        boxes=MappingProxyType({f: box for f, box in boxes.items() if box is not None}),   # synthetic plans have no regions
        surface_rotations=MappingProxyType({n: surface_rotation(np.array(n), float(start.yaw)) for n in normals}),
        weight_scale=1.0 / (robot.mass * 9.81) ** 2,
    )


def model_with_soles(robot, armature: float = 0.0) -> tuple[pin.Model, dict]:
    """A copy of the robot's model with a frame at each foot's sole centre (soles.sole_frames) and at
    least `armature` (kg·m²) of reflected rotor inertia on every actuated joint; and the contact frame
    id of every foot (its sole frame) and hand (its contact patch, else its planned frame)."""
    model = pin.Model(robot.model)
    if armature:
        values = model.armature.copy()
        values[6:] = np.maximum(values[6:], armature)
        model.armature = values
    ids = {}
    for foot, (joint, placement) in sole_frames(robot, model).items():
        ids[foot] = model.addFrame(pin.Frame(SOLE_FRAME.format(foot), joint, model.getFrameId(model.names[joint]),
                                             placement, pin.FrameType.OP_FRAME))
    for hand in HANDS:
        ids[hand] = model.getFrameId(robot.model.frames[robot.contact_frame_id(hand)].name)
    return model, ids


def surface_rotation(normal: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """Rotation whose z axis is `normal` and whose x axis is the walking direction (yaw) projected."""
    z = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    x = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    x = x - z * (x @ z)
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 0.0, 1.0]) - z * z[2]
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])
