"""The MuJoCo model of a robot profile in a scene: MJCF text plus its mesh assets.

Bodies, joints and inertias come from the Robot's Pinocchio model (the URDF as the profile loaded it:
locked joints, limit overrides, extra frames), one body per Pinocchio joint with the joint's inertia
(fixed links already merged into it), so the two models are the same rigid-body system; collision
geometry from `shapes.simulation_shapes`; a free joint at the root; one motor per actuated joint
(gear 1, `ctrlrange` the torque limits); joint armature as the plan's dynamics used and no joint
damping or friction loss (the dynamic stage models none). The planned frames are sites named after
them. The scene's obstacles are boxes (convex meshes when not boxes) and its floor a plane; every
scene geom has priority over the robot's, so a contact's friction is the surface's μ. Robot geoms
collide with the scene only (the planner does not model self-collision). No welds, equality
constraints, mocap bodies or forces on the base.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import mujoco
import numpy as np
import pinocchio as pin
import trimesh

from ..errors import SpecError
from ..sequence import FEET
from .kinematics import contact_joint
from .shapes import SimShape, simulation_shapes, sole_boxes

#: Physics step (s). Contacts keep MuJoCo's default time constant (0.02 s), which needs a step of at
#: most 0.01 s; 1 ms resolves the stiff rotor-inertia dynamics and the controller's 2 ms period.
TIMESTEP = 1e-3
#: The floor plane's name (the scene's "ground" surface, or z = 0).
FLOOR = "floor"
ASSET_DIR = "assets"
#: Friction-to-normal impedance ratio of the elliptic cones. MuJoCo's default (1) makes friction as
#: soft as the normal direction, so a sole under a steady tangential load far inside its cone creeps
#: (measured: Valkyrie's stance sole slid 1.6 cm in 2.8 s at |f_t|/f_n = 0.34 with μ = 0.6); a
#: larger ratio makes static friction hold, as rubber on a deck does. μ itself is unchanged.
IMPRATIO = 10.0
#: Torsional and rolling friction of the surfaces (MuJoCo's defaults; the plan models neither).
SPIN_FRICTION, ROLL_FRICTION = 0.005, 0.0001


@dataclass(frozen=True, eq=False)
class SimModel:
    """The MJCF (`xml`, meshes referenced under ASSET_DIR/) and its assets (file name → bytes), with
    what the rest of the package needs: the Pinocchio joint order of the actuated joints, each
    surface's μ by geom name, and the links whose collision came from visual hulls."""

    xml: str
    assets: Mapping[str, bytes]
    joint_names: tuple[str, ...]
    friction: Mapping[str, float]
    visual_hull_links: tuple[str, ...]
    bodies: tuple[str, ...]    # MuJoCo body name of each Pinocchio joint (index 0: the world)
    surfaces: Mapping[str, str]   # contact surface name -> the scene geom it lies on

    def compile(self) -> mujoco.MjModel:
        return mujoco.MjModel.from_xml_string(self.xml, {f"{ASSET_DIR}/{k}": v for k, v in self.assets.items()})


def _fmt(values) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.atleast_1d(values))


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return np.array([w, x, y, z])


def _pose(element: ET.Element, placement: pin.SE3) -> None:
    element.set("pos", _fmt(placement.translation))
    element.set("quat", _fmt(_quat_wxyz(placement.rotation)))


def _joint_axis(model: pin.Model, joint: int) -> np.ndarray:
    """Unit rotation axis of revolute joint `joint` in its own frame (from its motion subspace)."""
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    column = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL)[:, model.joints[joint].idx_v]
    if model.joints[joint].nv != 1 or np.linalg.norm(column[:3]) > 1e-12:
        raise SpecError(model.names[joint], "type", "only revolute joints can be simulated")
    return column[3:] / np.linalg.norm(column[3:])


def _body_name(model: pin.Model, joint: int) -> str:
    """The first link (BODY frame) the joint moves, else the joint's name."""
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
            return frame.name
    return model.names[joint]


def _inertial(body: ET.Element, inertia: pin.Inertia) -> None:
    I = inertia.inertia
    ET.SubElement(body, "inertial", pos=_fmt(inertia.lever), mass=f"{inertia.mass:.17g}",
                  fullinertia=_fmt([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]))


def _stl(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    trimesh.Trimesh(vertices=vertices, faces=faces, process=False).export(buffer, file_type="stl")
    return buffer.getvalue()


def _geom(body: ET.Element, asset: ET.Element, assets: dict, shape: SimShape, index: int) -> None:
    attributes = dict(name=f"{shape.link}:{index}", contype="1", conaffinity="0", group="3")
    if shape.kind == "mesh":
        mesh = f"mesh{len(assets)}"
        assets[f"{mesh}.stl"] = _stl(shape.vertices, shape.faces)
        ET.SubElement(asset, "mesh", name=mesh, file=f"{mesh}.stl")
        attributes.update(type="mesh", mesh=mesh)
    else:
        attributes.update(type=shape.kind, size=_fmt(shape.size))
    _pose(ET.SubElement(body, "geom", **attributes), shape.placement)


def _robot_bodies(model: pin.Model, frames: Mapping[str, int], shapes, worldbody, asset, assets,
                  armature: np.ndarray) -> list[str]:
    """Nested bodies in Pinocchio's joint order; returns the actuated joint names in that order."""
    bodies = {0: worldbody}
    actuated = []
    for joint in range(1, model.njoints):
        body = ET.SubElement(bodies[model.parents[joint]], "body", name=_body_name(model, joint))
        _pose(body, model.jointPlacements[joint])
        bodies[joint] = body
        if joint == 1:
            ET.SubElement(body, "freejoint", name="root")
        else:
            index = model.joints[joint].idx_v - 6
            ET.SubElement(body, "joint", name=model.names[joint], type="hinge", axis=_fmt(_joint_axis(model, joint)),
                          range=_fmt([model.lowerPositionLimit[index + 7], model.upperPositionLimit[index + 7]]),
                          limited="true", armature=f"{armature[index]:.17g}", damping="0", frictionloss="0")
            actuated.append(model.names[joint])
        _inertial(body, model.inertias[joint])
    counts: dict[str, int] = {}
    for shape in shapes:
        counts[shape.link] = counts.get(shape.link, -1) + 1
        _geom(bodies[shape.joint], asset, assets, shape, counts[shape.link])
    for planned, frame_id in frames.items():
        frame = model.frames[frame_id]
        _pose(ET.SubElement(bodies[frame.parentJoint], "site", name=planned, size="0.01", group="4"), frame.placement)
    return actuated


def _box_of(vertices: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(centre, half sizes, rotation) when the polytope with facet normals A (6 rows) is a box."""
    if len(A) != 6:
        return None
    axes = []
    for normal in A:
        if not any(abs(abs(normal @ axis) - 1.0) < 1e-9 for axis in axes):
            axes.append(normal)
    if len(axes) != 3 or abs(np.linalg.det(np.array(axes))) < 1 - 1e-9:
        return None
    rotation = np.array(axes).T
    if np.linalg.det(rotation) < 0:
        rotation[:, 2] *= -1
    local = vertices @ rotation
    low, high = local.min(axis=0), local.max(axis=0)
    return rotation @ ((low + high) / 2), (high - low) / 2, rotation


def surface_geoms(scene) -> dict[str, str]:
    """The scene geom (floor or obstacle name) each contact surface lies on."""
    owners = {}
    for surface in scene.surfaces:
        owner = FLOOR if surface.name == "ground" else None
        for obstacle in scene.obstacles:
            if owner is None and np.all(obstacle.A @ surface.point <= obstacle.b + 1e-6):
                owner = obstacle.name
        if owner is None:
            raise SpecError(scene.path or scene.name, f"surfaces.{surface.name}", "lies on no obstacle")
        owners[surface.name] = owner
    return owners


def surface_friction(scene, mu) -> dict[str, float]:
    """μ per scene geom name: the floor's and each obstacle's from the surfaces on it (`mu(name)`)."""
    friction = {}
    for surface_name, owner in surface_geoms(scene).items():
        value = mu(surface_name)
        if owner in friction and friction[owner] != value:
            raise SpecError(scene.path or scene.name, f"surfaces.{surface_name}",
                            f"{owner} carries surfaces with different friction ({friction[owner]} and {value})")
        friction[owner] = value
    return friction


def _scene_geoms(scene, worldbody, asset, assets, friction: Mapping[str, float], default_mu: float) -> None:
    common = dict(contype="0", conaffinity="1", priority="1", condim="3")

    def mu(name):
        return _fmt([friction.get(name, default_mu), SPIN_FRICTION, ROLL_FRICTION])

    ground = next((s for s in scene.surfaces if s.name == "ground"), None)
    point, normal = (ground.point, ground.normal) if ground is not None else (np.zeros(3), np.array([0.0, 0.0, 1.0]))
    ET.SubElement(worldbody, "geom", name=FLOOR, type="plane", size="0 0 1", pos=_fmt(point), zaxis=_fmt(normal),
                  friction=mu(FLOOR), **common)
    for obstacle in scene.obstacles:
        box = _box_of(obstacle.vertices, obstacle.A)
        if box is not None:
            centre, half, rotation = box
            geom = ET.SubElement(worldbody, "geom", name=obstacle.name, type="box", size=_fmt(half),
                                 friction=mu(obstacle.name), **common)
            _pose(geom, pin.SE3(rotation, centre))
        else:
            hull = trimesh.Trimesh(vertices=obstacle.vertices).convex_hull
            mesh = f"obstacle{len(assets)}"
            assets[f"{mesh}.stl"] = _stl(hull.vertices, hull.faces)
            ET.SubElement(asset, "mesh", name=mesh, file=f"{mesh}.stl")
            ET.SubElement(worldbody, "geom", name=obstacle.name, type="mesh", mesh=mesh, friction=mu(obstacle.name), **common)


def build_model(robot, scene, armature: np.ndarray, mu, default_mu: float, timestep: float = TIMESTEP) -> SimModel:
    """The MuJoCo model of `robot` in `scene`: `armature` (kg·m², per actuated joint in the robot's
    order) and `mu(surface name)` as the plan's dynamics used; `default_mu` for obstacles without a
    named surface."""
    model = robot.model
    shapes = simulation_shapes(model, robot.collision_model)
    shapes += sole_boxes(robot, shapes, {foot: contact_joint(model, robot, foot) for foot in FEET})
    root = ET.Element("mujoco", model=f"{robot.name}_{scene.name}")
    ET.SubElement(root, "compiler", angle="radian", meshdir=ASSET_DIR, inertiafromgeom="false", autolimits="true")
    option = ET.SubElement(root, "option", timestep=f"{timestep:.17g}", integrator="implicitfast", cone="elliptic",
                           impratio=f"{IMPRATIO:g}", gravity=_fmt(model.gravity.linear))
    ET.SubElement(option, "flag", multiccd="enable")
    ET.SubElement(root, "size", memory="64M")
    asset = ET.SubElement(root, "asset")
    worldbody = ET.SubElement(root, "worldbody")
    assets: dict[str, bytes] = {}
    friction = surface_friction(scene, mu)
    _scene_geoms(scene, worldbody, asset, assets, friction, default_mu)
    armature = np.asarray(armature, dtype=float)
    if armature.shape != (model.nv - 6,):
        raise SpecError("plan", "dynamic.armature", f"expected {model.nv - 6} values, got {armature.shape}")
    actuated = _robot_bodies(model, robot.frame_ids, shapes, worldbody, asset, assets, armature)
    actuators = ET.SubElement(root, "actuator")
    for name in actuated:
        limit = model.effortLimit[model.joints[model.getJointId(name)].idx_v]
        ET.SubElement(actuators, "motor", name=name, joint=name, gear="1", ctrlrange=_fmt([-limit, limit]), ctrllimited="true")
    ET.indent(root)
    return SimModel(xml=ET.tostring(root, encoding="unicode"), assets=MappingProxyType(assets),
                    joint_names=tuple(actuated), friction=MappingProxyType({**{FLOOR: default_mu}, **friction}),
                    visual_hull_links=tuple(sorted({s.link for s in shapes if s.source not in ("collision", "sole patch")})),
                    bodies=("world", *(_body_name(model, j) for j in range(1, model.njoints))),
                    surfaces=MappingProxyType(surface_geoms(scene)))
