"""Collision geometry for the dynamic stage and a Crocoddyl residual of coal distances.

Robot side: the collision geometry of `robot.collision_model`, each mesh replaced by its convex hull
(coal.Convex, so that coal returns signed distances and witness normals when penetrating). A joint
whose links have no collision geometry at all (Valkyrie's model ships only two foot boxes) gets the
convex hulls of its visual meshes instead, so the barrier covers the whole body. Obstacle side: one
coal.Convex per scene obstacle (its vertices).

`DistanceResidual` is one scalar per (robot geometry, obstacle) pair: the signed distance (m). Its
Jacobian is -n^T J_p, n the unit normal from the robot's witness point p to the obstacle and J_p the
world-frame linear Jacobian of p moving with its joint. It is written in Python (Crocoddyl 3.2.1 here
has no ResidualModelPairCollision), so it is only attached to knots where it can matter.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import crocoddyl
import numpy as np
import pinocchio as pin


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


IDENTITY = coal.Transform3s()


def signed_distance(shape, placement: pin.SE3, obstacle, request, result) -> tuple[float, np.ndarray, np.ndarray]:
    """(distance, witness point on the robot, unit normal robot → obstacle), world frame."""
    result.clear()
    transform = coal.Transform3s(placement.rotation, placement.translation)
    distance = coal.distance(shape, transform, obstacle, IDENTITY, request, result)
    p1 = np.array(result.getNearestPoint1())
    normal = np.array(result.normal)
    n = np.linalg.norm(normal)
    if n < 1e-12:
        delta = np.array(result.getNearestPoint2()) - p1
        n = np.linalg.norm(delta)
        normal = delta / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])
    else:
        normal = normal / n
    return float(distance), p1, normal


class DistanceData(crocoddyl.ResidualDataAbstract):
    def __init__(self, model, collector):
        crocoddyl.ResidualDataAbstract.__init__(self, model, collector)
        self.pinocchio = collector.pinocchio
        self.points = np.zeros((model.nr, 3))
        self.normals = np.zeros((model.nr, 3))


class DistanceResidual(crocoddyl.ResidualModelAbstract):
    """Signed distances (m) of `pairs` = ((RobotShape, coal obstacle), ...); see the module docstring."""

    def __init__(self, state, nu: int, pairs):
        crocoddyl.ResidualModelAbstract.__init__(self, state, len(pairs), nu, True, False, False)
        self.pairs = tuple(pairs)
        self.pin_model = state.pinocchio
        self.request = coal.DistanceRequest()
        self.result = coal.DistanceResult()
        self.errors: list[str] = []

    def calc(self, data, x, u=None):
        try:
            oMi = data.pinocchio.oMi
            for i, (shape, obstacle) in enumerate(self.pairs):
                d, p, n = signed_distance(shape.shape, oMi[shape.joint] * shape.placement, obstacle, self.request, self.result)
                data.r[i] = d
                data.points[i] = p
                data.normals[i] = n
        except Exception as error:  # an exception must not cross the C++ boundary (std::terminate)
            self.errors.append(repr(error))
            data.r[:] = np.nan

    def calcDiff(self, data, x, u=None):
        try:
            nv = self.state.nv
            pdata = data.pinocchio
            Rx = np.zeros((self.nr, 2 * nv))
            for i, (shape, _) in enumerate(self.pairs):
                J = pin.getJointJacobian(self.pin_model, pdata, shape.joint, pin.LOCAL_WORLD_ALIGNED)
                r = data.points[i] - pdata.oMi[shape.joint].translation
                J_point = J[:3] - pin.skew(r) @ J[3:]
                Rx[i, :nv] = -data.normals[i] @ J_point
            if data.Rx.ndim == 1:          # eigenpy hands a one-row matrix out as a vector
                data.Rx[:] = Rx[0]
            else:
                data.Rx[:, :] = Rx
        except Exception as error:
            self.errors.append(repr(error))
            data.Rx[...] = np.nan

    def createData(self, collector):
        return DistanceData(self, collector)
