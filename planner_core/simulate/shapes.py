"""The robot's collision shapes for the physics engine, from the Robot's geometry models.

Every link keeps the geometry of the robot's completed collision model (`Robot.collision_model`,
with the convex hulls of its visual meshes where the URDF's collision geometry is missing or a token:
planner_core.robot.collision_geometry), the one geometry the planner, its checks and the simulation
share. Token spheres (smaller than TOKEN_SPHERE_RADIUS: G1's feet have four 5 mm spheres at the sole
corners) are left out where the link has other geometry.

A sole whose link has no box gets one more shape, a thin box at its sole patch (`sole_boxes`):
MuJoCo collides a convex mesh with a plane at no more than four of its vertices, chosen by its support
search, not at the corners of its flat bottom (measured on G1's sole hulls, whose flat bottom spans
the patch's 20.8 x 7.6 cm: contacts at x ±8.3, y ±2.9 cm around its centre, and one to three points
once the centre of pressure neared an edge). The box's four bottom corners are the patch's, the
support the planner's and the controller's contact model assume.

Shapes are expressed in the frame of the Pinocchio joint that carries them (`joint`), metres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
import trimesh

from ..errors import SpecError

#: Collision spheres below this radius (m) mark contact points, not a link's shape.
TOKEN_SPHERE_RADIUS = 0.01
#: Half thickness (m) of the box added at a sole patch (its bottom face is the patch).
SOLE_BOX_HALF_HEIGHT = 2.5e-3
#: Largest vertex count of a convex hull given to the physics engine (its support searches scale with it).
MAX_HULL_VERTICES = 200


@dataclass(frozen=True, eq=False)
class SimShape:
    """One collision shape: `kind` box (size = half sides), sphere (radius), cylinder or capsule
    (radius, half length along z), or mesh (a convex hull: `vertices` k×3, `faces` m×3). `placement`
    is the shape's pose in its joint's frame; `source` says where it came from."""

    name: str
    link: str
    joint: int
    placement: pin.SE3
    kind: str
    size: np.ndarray
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    source: str = "collision"


def convex_hull(points: np.ndarray, max_vertices: int = MAX_HULL_VERTICES) -> trimesh.Trimesh:
    """Convex hull of `points` (k×3) with at most `max_vertices` vertices: where the full hull has
    more, the hull of `max_vertices` of its vertices chosen by farthest-point sampling (from the one
    farthest from the centroid), which lies inside the full hull."""
    hull = trimesh.Trimesh(vertices=np.asarray(points, dtype=float)).convex_hull
    vertices = np.asarray(hull.vertices)
    if len(vertices) <= max_vertices:
        return hull
    chosen = [int(np.argmax(np.linalg.norm(vertices - vertices.mean(axis=0), axis=1)))]
    distance = np.linalg.norm(vertices - vertices[chosen[0]], axis=1)
    for _ in range(max_vertices - 1):
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(vertices - vertices[chosen[-1]], axis=1))
    return trimesh.Trimesh(vertices=vertices[chosen]).convex_hull


def _is_token(item: pin.GeometryObject) -> bool:
    return isinstance(item.geometry, coal.Sphere) and item.geometry.radius < TOKEN_SPHERE_RADIUS


def _primitive(item: pin.GeometryObject, link: str) -> SimShape | None:
    shape = item.geometry
    common = dict(name=item.name, link=link, joint=int(item.parentJoint), placement=pin.SE3(item.placement))
    if isinstance(shape, coal.Box):
        return SimShape(kind="box", size=np.asarray(shape.halfSide, dtype=float), **common)
    if isinstance(shape, coal.Sphere):
        return SimShape(kind="sphere", size=np.array([shape.radius]), **common)
    if isinstance(shape, coal.Capsule):
        return SimShape(kind="capsule", size=np.array([shape.radius, shape.halfLength]), **common)
    if isinstance(shape, coal.Cylinder):
        return SimShape(kind="cylinder", size=np.array([shape.radius, shape.halfLength]), **common)
    return None


def _mesh_shape(item: pin.GeometryObject, link: str, hull: trimesh.Trimesh, source: str) -> SimShape:
    return SimShape(name=item.name, link=link, joint=int(item.parentJoint), placement=pin.SE3(item.placement),
                    kind="mesh", size=np.zeros(0), vertices=np.asarray(hull.vertices, dtype=float),
                    faces=np.asarray(hull.faces, dtype=np.int64), source=source)


def _collision_shape(item: pin.GeometryObject, link: str) -> SimShape:
    primitive = _primitive(item, link)
    if primitive is not None:
        return primitive
    if isinstance(item.geometry, coal.ConvexBase):
        return _mesh_shape(item, link, convex_hull(np.asarray(item.geometry.points(), dtype=float)), "collision")
    if hasattr(item.geometry, "vertices") and callable(item.geometry.vertices):
        return _mesh_shape(item, link, convex_hull(np.asarray(item.geometry.vertices(), dtype=float)), "collision")
    if item.meshPath and os.path.isfile(item.meshPath):
        mesh = trimesh.load(item.meshPath, force="mesh", skip_materials=True)   # positions only: no texture decoding
        return _mesh_shape(item, link, convex_hull(np.asarray(mesh.vertices) * np.asarray(item.meshScale)), "collision")
    raise SpecError(item.name, "geometry", f"unsupported collision shape {type(item.geometry).__name__}")


def simulation_shapes(model: pin.Model, collision: pin.GeometryModel) -> tuple[SimShape, ...]:
    """Every link's collision shapes (see the module docstring), in geometry-model order."""
    by_link: dict[str, list] = {}
    for item in collision.geometryObjects:
        by_link.setdefault(model.frames[item.parentFrame].name, []).append(item)
    shapes = []
    for link, items in by_link.items():
        solid = [item for item in items if not _is_token(item)]
        shapes += [_collision_shape(item, link) for item in (solid or items)]
    return tuple(shapes)


def sole_boxes(robot, shapes, sole_joints: dict) -> tuple[SimShape, ...]:
    """Per foot whose sole link (`sole_joints[foot]`, its Pinocchio joint) has no box among `shapes`: a
    box of the sole patch's half extents (robot.sole_half_extents, the foot's axes in the standing pose)
    and SOLE_BOX_HALF_HEIGHT, its bottom face on the patch (module docstring)."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q0)
    out = []
    for foot, joint in sole_joints.items():
        if any(s.joint == joint and s.kind == "box" for s in shapes):
            continue
        foot_frame = data.oMf[robot.frame_ids[foot]]
        centre = foot_frame.translation + robot.sole_offset[foot] + foot_frame.rotation[:, 2] * SOLE_BOX_HALF_HEIGHT
        placement = data.oMi[joint].actInv(pin.SE3(foot_frame.rotation, centre))
        hx, hy = robot.sole_half_extents[foot]
        link = next((s.link for s in shapes if s.joint == joint), model.names[joint])
        out.append(SimShape(name=f"{foot}_sole", link=link, joint=int(joint), placement=placement, kind="box",
                            size=np.array([hx, hy, SOLE_BOX_HALF_HEIGHT]), source="sole patch"))
    return tuple(out)
