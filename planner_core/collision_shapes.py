"""Convex collision shapes of a robot and of a scene's obstacles (coal), shared by the dynamic stage's
barrier, the independent verification and the simulation.

Robot side: every geometry object of `robot.collision_model` (the URDF's collision geometry completed
with visual hulls, planner_core.robot.collision_geometry), each mesh replaced by its convex hull
(coal.Convex, so that coal returns signed distances and witness normals when penetrating).
Obstacle side: one coal.Convex per scene obstacle (its vertices, world coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from .robot.collision_geometry import HULL_SUFFIX, convex


@dataclass(frozen=True, eq=False)
class RobotShape:
    name: str
    joint: int
    placement: pin.SE3          # geometry frame in its joint frame
    shape: object               # coal.CollisionGeometry (Convex, Box, Sphere, Cylinder, ...)
    from_visual: bool = False   # a visual mesh's hull (robot.collision_geometry), not the URDF's collision


def _convex(geometry):
    if isinstance(geometry, coal.BVHModelBase):
        mesh = geometry.clone()
        mesh.buildConvexHull(True, "Qt")
        return mesh.convex
    return geometry


def robot_shapes(robot) -> tuple[RobotShape, ...]:
    """Convex collision shapes of the robot (see the module docstring); `from_visual` marks the visual
    hulls. The simulation and any other consumer of the robot's collision geometry calls this."""
    return tuple(
        RobotShape(obj.name, int(obj.parentJoint), pin.SE3(obj.placement), _convex(obj.geometry),
                   obj.name.endswith(HULL_SUFFIX))
        for obj in robot.collision_model.geometryObjects
    )


def shape_vertices(shape) -> np.ndarray | None:
    """Vertices (n × 3, m, shape frame) of a convex shape, None for a primitive (box, sphere, ...)."""
    return np.asarray(shape.points(), dtype=float) if isinstance(shape, coal.ConvexBase) else None


def obstacle_shapes(scene) -> tuple[tuple[str, object], ...]:
    """(name, coal.Convex) per scene obstacle, in world coordinates."""
    return tuple((obstacle.name, convex(np.ascontiguousarray(obstacle.vertices, dtype=float))) for obstacle in scene.obstacles)
