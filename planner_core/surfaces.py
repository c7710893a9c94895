"""Where on a contact surface a hand may press: the obstacle face that the surface's plane lies on, and
a point projected onto that face with a margin from its edges.

A scene surface is a plane (point, outward normal). Its extent is the face of an obstacle lying in that
plane with the obstacle behind it (the jamb's inner face, 5 cm deep and 2.2 m high); a surface on no
obstacle (the ground) is unbounded.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection

#: Distance (m) within which an obstacle's vertex lies in a surface's plane.
PLANE_TOLERANCE = 1e-6
#: A hand's contact point keeps this distance (m) from the edges of the face it presses on: on the
#: knee-knocker's 5 cm deep jamb faces it leaves the middle 2 cm.
EDGE_MARGIN = 0.015


def plane_axes(normal: np.ndarray) -> np.ndarray:
    """Two unit vectors (2 × 3) spanning the plane with unit normal `normal`."""
    n = np.asarray(normal, dtype=float)
    seed = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = seed - n * (seed @ n)
    u /= np.linalg.norm(u)
    return np.vstack([u, np.cross(n, u)])


def surface_obstacle(scene, surface) -> int | None:
    """The index of the obstacle that has a face in `surface`'s plane and lies behind it, or None."""
    for index, obstacle in enumerate(scene.obstacles):
        heights = surface.distance(obstacle.vertices)
        if (np.abs(heights) < PLANE_TOLERANCE).sum() >= 3 and np.all(heights < PLANE_TOLERANCE):
            return index
    return None


def surface_face(scene, surface) -> np.ndarray | None:
    """The vertices (k × 3, world m) of the obstacle face that `surface` lies on, or None (unbounded)."""
    index = surface_obstacle(scene, surface)
    if index is None:
        return None
    vertices = np.asarray(scene.obstacles[index].vertices)
    return vertices[np.abs(surface.distance(vertices)) < PLANE_TOLERANCE]


def project_onto_face(point: np.ndarray, surface, face: np.ndarray | None, margin: float = EDGE_MARGIN) -> np.ndarray:
    """`point` projected onto the surface's plane and, if the surface has a face, into that face shrunk
    by `margin` (the closest such point; the face's centre line if it is narrower than 2 margin)."""
    point = np.asarray(point, dtype=float)
    on_plane = point - surface.distance(point) * surface.normal
    if face is None:
        return on_plane
    axes = plane_axes(surface.normal)
    origin = np.asarray(surface.point, dtype=float)
    flat = (face - origin) @ axes.T
    hull = ConvexHull(flat)
    normals, offsets = hull.equations[:, :2], hull.equations[:, 2] + margin   # n·x + offset <= 0 inside
    target = (on_plane - origin) @ axes.T
    centre = flat[hull.vertices].mean(axis=0)
    if np.any(normals @ centre + offsets >= 0.0):          # narrower than 2 margin: shrink less
        offsets = hull.equations[:, 2] + 0.5 * float(-(hull.equations[:, :2] @ centre + hull.equations[:, 2]).min())
    if np.all(normals @ target + offsets <= 0.0):
        return on_plane
    corners = HalfspaceIntersection(np.column_stack([normals, offsets]), centre).intersections
    corners = corners[ConvexHull(corners).vertices]
    best, distance = target, np.inf
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        s = np.clip((target - a) @ (b - a) / max((b - a) @ (b - a), 1e-18), 0.0, 1.0)
        candidate = a + s * (b - a)
        if np.linalg.norm(candidate - target) < distance:
            best, distance = candidate, float(np.linalg.norm(candidate - target))
    return origin + best @ axes


def beside_face(point: np.ndarray, surface, face: np.ndarray | None) -> float:
    """How far (m) `point`, projected onto the surface's plane, lies outside the face (0 inside it, and
    on a surface without a face)."""
    point = np.asarray(point, dtype=float)
    on_plane = point - surface.distance(point) * surface.normal
    return float(np.linalg.norm(project_onto_face(point, surface, face, margin=0.0) - on_plane))
