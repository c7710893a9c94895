"""Collision geometry for the dynamic stage and a Crocoddyl residual of coal distances.

Robot side: the collision geometry of `robot.collision_model`, each mesh replaced by its convex hull
(coal.Convex, so that coal returns signed distances and witness normals when penetrating). A joint
whose links have no collision geometry at all (Valkyrie's model ships only two foot boxes) gets the
convex hulls of its visual meshes instead, so the barrier covers the whole body. Obstacle side: one
coal.Convex per scene obstacle (its vertices).

`distance_residual` is one scalar per (robot shape, obstacle) pair: the signed distance (m). Its
Jacobian is -n^T J_p, n the unit normal from the robot's witness point p to the obstacle and J_p the
world-frame linear Jacobian of p moving with its joint. It is compiled (`_distance.cpp`, built by
setup.py): Crocoddyl 3.2.1's Python package has no pair-collision residual, and the same residual
written in Python cost 51 µs per pair against 4.4 µs compiled (G1, 152 pairs; measured), 0.5-0.7 s
per FDDP iteration of the G1 crossing. It is still only attached to knots where it can matter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import crocoddyl  # noqa: F401  (loads libcrocoddyl, which _distance links against)
import numpy as np
import pinocchio as pin

try:
    from . import _distance
except ImportError as error:  # an editable checkout that was never built (setup.py compiles it)
    raise ImportError("planner_core.dynamic._distance, the compiled collision residual, is not built: "
                      "run `pip install -e .` in the project folder (it needs a C++17 compiler)") from error


@dataclass(frozen=True, eq=False)
class RobotShape:
    name: str
    joint: int
    placement: pin.SE3          # geometry frame in its joint frame
    shape: object               # coal.CollisionGeometry (Convex, Box, Sphere, Cylinder, ...)
    from_visual: bool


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
        shapes.append(RobotShape(obj.name, int(obj.parentJoint), pin.SE3(obj.placement), _convex(obj.geometry), False))
        covered.add(int(obj.parentJoint))
    for obj in robot.visual_model.geometryObjects:
        if int(obj.parentJoint) in covered or int(obj.parentJoint) == 0:
            continue
        geometry = obj.geometry
        if hasattr(geometry, "buildConvexHull") and hasattr(obj, "meshScale"):
            scale = np.asarray(obj.meshScale, dtype=float)
            if np.allclose(scale, 1.0):
                shapes.append(RobotShape(obj.name, int(obj.parentJoint), pin.SE3(obj.placement), _convex(geometry), True))
            else:
                convex = convex_hull(np.asarray(geometry.vertices(), dtype=float) * scale)
                shapes.append(RobotShape(obj.name, int(obj.parentJoint), pin.SE3(obj.placement), convex, True))
    return tuple(shapes)


def convex_hull(points: np.ndarray):
    """coal.Convex hull of a point set (n × 3)."""
    vector = coal.StdVec_Vec3s()
    for point in np.asarray(points, dtype=float):
        vector.append(point)
    return coal.Convex.convexHull(vector, False, "")


def obstacle_shapes(scene) -> tuple[tuple[str, object], ...]:
    """(name, coal.Convex) per scene obstacle, in world coordinates."""
    out = []
    for obstacle in scene.obstacles:
        vertices = np.ascontiguousarray(obstacle.vertices, dtype=float)
        out.append((obstacle.name, convex_hull(vertices)))
    return tuple(out)


def distance_residual(state, nu: int, shapes, obstacles, pairs, exact_below: float = math.inf, lookback: float = 0.0):
    """The compiled residual (see the module docstring): signed distances (m) of `pairs`, each
    (index into `shapes`, index into `obstacles`); `obstacles` as from obstacle_shapes. A pair whose
    cheap lower bound exceeds `exact_below` (m) takes that bound, with a zero Jacobian row, instead
    of coal's distance: exact for a barrier that acts only below it (its `distances` stay exact).
    With `lookback` h > 0 (s) the distances are those at q ⊕ (-h v) for the state x = (q, v): between
    knots, where q[k] = q[k-1] ⊕ v[k] dt (symplectic Euler), h = s dt is a fraction s back from knot k."""
    return _distance.ShapeDistanceResidual(state, int(nu), [(s.joint, s.placement, s.shape) for s in shapes],
                                           [geometry for _, geometry in obstacles], [tuple(map(int, p)) for p in pairs],
                                           float(exact_below), float(lookback))
