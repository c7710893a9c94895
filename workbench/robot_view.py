"""The robot's visual meshes in the viser scene (decimated for display), posed from a configuration;
and q(t) between the knots of a recorded motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import viser

from planner_core.geometry import quat_wxyz_from_xyzw
from planner_core.robot import Robot

ROBOT_DEFAULT_COLOR = (180, 180, 190)


def wxyz_from_rotation(rotation: np.ndarray) -> np.ndarray:
    return quat_wxyz_from_xyzw(pin.Quaternion(np.asarray(rotation)).coeffs())


#: Visual meshes are decimated to at most this many triangles each (fast-simplification).
MAX_FACES_PER_MESH = 1500


class RobotView:
    """The robot's visual meshes (Pinocchio visual model), posed with updateGeometryPlacements."""

    def __init__(self, server: viser.ViserServer, robot: Robot, root: str = "/robot", color: tuple | None = None,
                 opacity: float | None = None):
        """`color` (RGB 0-255) and `opacity` override the model's own (a ghost: one colour, translucent)."""
        import trimesh

        self.server, self.robot, self.root = server, robot, root
        self.data = robot.model.createData()       # our own Data: never shared with another thread
        self.geometry_data = pin.GeometryData(robot.visual_model)
        self.handles = []
        cache: dict[str, trimesh.Trimesh] = {}
        for index, geometry in enumerate(robot.visual_model.geometryObjects):
            mesh = self._mesh(geometry, cache, trimesh)
            if mesh is None:
                self.handles.append(None)
                continue
            rgba = np.asarray(geometry.meshColor, dtype=float)
            own = tuple(int(255 * c) for c in rgba[:3]) if rgba[3] > 0 and np.any(rgba[:3] > 0.25) else ROBOT_DEFAULT_COLOR
            handle = server.scene.add_mesh_simple(
                f"{root}/{index}_{geometry.name}", mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32),
                color=own if color is None else color, flat_shading=False, opacity=opacity,
            )
            self.handles.append(handle)
        self.q = None
        self.color = color

    @staticmethod
    def _mesh(geometry, cache, trimesh):
        path = getattr(geometry, "meshPath", "") or ""
        scale = np.asarray(getattr(geometry, "meshScale", np.ones(3)), dtype=float)
        if path and Path(path).exists():
            if path not in cache:
                mesh = trimesh.load(path, force="mesh")
                if len(mesh.faces) > MAX_FACES_PER_MESH:  # G1 ships 290k faces: too many for software WebGL
                    mesh = mesh.simplify_quadric_decimation(face_count=MAX_FACES_PER_MESH)
                cache[path] = mesh
            mesh = cache[path].copy()
            mesh.apply_scale(scale)
            return mesh
        shape = geometry.geometry
        name = type(shape).__name__
        if name == "Box":
            return trimesh.creation.box(extents=2.0 * np.asarray(shape.halfSide))
        if name == "Sphere":
            return trimesh.creation.icosphere(radius=float(shape.radius), subdivisions=2)
        if name == "Cylinder":
            return trimesh.creation.cylinder(radius=float(shape.radius), height=2.0 * float(shape.halfLength))
        if name == "Capsule":
            return trimesh.creation.capsule(radius=float(shape.radius), height=2.0 * float(shape.halfLength))
        return None

    def pose(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        self.q = q
        pin.forwardKinematics(self.robot.model, self.data, q)
        pin.updateGeometryPlacements(self.robot.model, self.data, self.robot.visual_model, self.geometry_data)
        with self.server.atomic():
            for handle, placement in zip(self.handles, self.geometry_data.oMg):
                if handle is None:
                    continue
                handle.position = placement.translation.copy()
                handle.wxyz = wxyz_from_rotation(placement.rotation)

    def set_color(self, color: tuple) -> None:
        with self.server.atomic():
            for handle in self.handles:
                if handle is not None:
                    handle.color = color

    def remove(self) -> None:
        for handle in self.handles:
            if handle is not None:
                handle.remove()
        self.handles = []


def interpolate_configuration(model: pin.Model, times: np.ndarray, qs: np.ndarray, t: float) -> np.ndarray:
    """q(t) from the dynamic knots, with pin.interpolate between neighbours."""
    times = np.asarray(times, dtype=float)
    if t <= times[0]:
        return np.asarray(qs[0], dtype=float)
    if t >= times[-1]:
        return np.asarray(qs[-1], dtype=float)
    k = int(np.searchsorted(times, t, side="right")) - 1
    span = times[k + 1] - times[k]
    alpha = 0.0 if span <= 0 else (t - times[k]) / span
    return pin.interpolate(model, np.asarray(qs[k], dtype=float), np.asarray(qs[k + 1], dtype=float), alpha)
