"""Convex collision shapes of a robot and of a scene's obstacles (coal), shared by the dynamic stage's
barrier and the independent verification.

Robot side: the collision geometry of `robot.collision_model`, each mesh replaced by its convex hull
(coal.Convex, so that coal returns signed distances and witness normals when penetrating). A joint
whose links have no collision geometry at all (Valkyrie's model ships only two foot boxes) gets the
convex hulls of its visual meshes instead, so that the whole body is covered. Obstacle side: one
coal.Convex per scene obstacle (its vertices, world coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin


@dataclass(frozen=True, eq=False)
class RobotShape:
    name: str
    joint: int
    placement: pin.SE3          # geometry frame in its joint frame
    shape: object               # coal.CollisionGeometry (Convex, Box, Sphere, Cylinder, ...)


def _convex(geometry):
    if isinstance(geometry, (coal.BVHModelOBBRSS, coal.BVHModelBase)) or hasattr(geometry, "buildConvexHull"):
        mesh = geometry.clone() if hasattr(geometry, "clone") else geometry
        mesh.buildConvexHull(True, "Qt")
        return mesh.convex
    return geometry


def robot_shapes(robot) -> tuple[RobotShape, ...]:
    """Convex collision shapes of the robot (see the module docstring)."""
    shapes = []
    covered = set()
    for obj in robot.collision_model.geometryObjects:
        shapes.append(RobotShape(obj.name, int(obj.parentJoint), pin.SE3(obj.placement), _convex(obj.geometry)))
        covered.add(int(obj.parentJoint))
    for obj in robot.visual_model.geometryObjects:
        if int(obj.parentJoint) in covered or int(obj.parentJoint) == 0:
            continue
        geometry = obj.geometry
        if hasattr(geometry, "buildConvexHull") and hasattr(obj, "meshScale"):
            scale = np.asarray(obj.meshScale, dtype=float)
            if np.allclose(scale, 1.0):
                shapes.append(RobotShape(obj.name, int(obj.parentJoint), pin.SE3(obj.placement), _convex(geometry)))
            else:
                convex = convex_hull(np.asarray(geometry.vertices(), dtype=float) * scale)
                shapes.append(RobotShape(obj.name, int(obj.parentJoint), pin.SE3(obj.placement), convex))
    return tuple(shapes)


def convex_hull(points: np.ndarray):
    """coal.Convex hull of a point set (n × 3)."""
    vector = coal.StdVec_Vec3s()
    for point in np.asarray(points, dtype=float):
        vector.append(point)
    return coal.Convex.convexHull(vector, False, "")


def obstacle_shapes(scene) -> tuple[tuple[str, object], ...]:
    """(name, coal.Convex) per scene obstacle, in world coordinates."""
    return tuple((obstacle.name, convex_hull(np.ascontiguousarray(obstacle.vertices, dtype=float))) for obstacle in scene.obstacles)
