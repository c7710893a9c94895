"""The robot's collision geometry, the one source for every consumer (the dynamic stage's barrier, the
clearance verification, the workbench, the simulation): the URDF's collision geometry plus, as
`coal.Convex` objects named `<visual name>_hull`, the convex hull of the visual meshes of

- every link the profile names in `collision_from_visual` (link names or shell patterns): where the
  URDF's collision geometry is a token (G1's feet are four 5 mm spheres) or smaller than the link;
- every link that has visual meshes but no collision geometry at all (G1's hands and pelvis, all of
  Valkyrie but its feet), so that no part of the robot the scene can touch goes unseen.

Each hull is decimated to at most MAX_HULL_VERTICES of its own vertices (hull_vertices): what that cuts
off is below a millimetre on the packaged robots (`hull_loss`, checked by tests/test_collision_geometry.py).
The decimated vertices are kept in the user cache, keyed by the mesh's vertices (about 1.5 s of G1's
load, see docs/benchmarks.md).
"""

from __future__ import annotations

import fnmatch

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull

from ..cache import cached_array, content_key
from ..spec import Fields

#: Most vertices kept in a link's visual hull (the issue's budget; coal's GJK cost grows with it).
MAX_HULL_VERTICES = 200
#: Vertices added per round while decimating a hull (one per hull face).
ROUND_VERTICES = 8
#: Bump when hull_vertices changes, so that cached hulls are recomputed.
HULL_VERSION = "1"
#: Suffix of the geometry objects added from visual meshes.
HULL_SUFFIX = "_hull"


def hull_vertices(points: np.ndarray, budget: int = MAX_HULL_VERTICES) -> np.ndarray:
    """The vertices (k × 3, k ≤ budget) of the convex hull of `points` (n × 3, m). A hull with more
    than `budget` vertices is rebuilt greedily from its own vertices: start from the extreme points
    along 26 directions, then add, a few at a time (one per face), the vertices farthest outside the
    hull so far, which keeps the largest distance cut off (hull_loss) small."""
    points = np.asarray(points, dtype=float)
    vertices = points[ConvexHull(points).vertices]
    if len(vertices) <= budget:
        return vertices
    directions = np.array([[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if x or y or z])
    chosen = set(np.argmax(vertices @ directions.T, axis=0).tolist())
    while len(chosen) < budget:
        hull = ConvexHull(vertices[sorted(chosen)])
        outside = vertices @ hull.equations[:, :3].T + hull.equations[:, 3]
        face, distance = np.argmax(outside, axis=1), np.max(outside, axis=1)
        order = [i for i in np.argsort(-distance) if distance[i] > 1e-9]
        if not order:
            break
        picked, faces = [], set()
        for i in order:
            if face[i] not in faces:
                picked.append(int(i))
                faces.add(face[i])
            if len(picked) == min(ROUND_VERTICES, budget - len(chosen)):
                break
        chosen.update(picked)
    kept = vertices[sorted(chosen)]
    return kept[ConvexHull(kept).vertices]


def cached_hull_vertices(points: np.ndarray) -> np.ndarray:
    """hull_vertices(points), from the user cache when these exact points were decimated before."""
    points = np.ascontiguousarray(points, dtype=float)
    key = content_key(f"hull-{HULL_VERSION}-{MAX_HULL_VERTICES}-{ROUND_VERTICES}", str(points.shape), points.tobytes())
    return cached_array("hulls", key, lambda: hull_vertices(points))


def hull_loss(points: np.ndarray, vertices: np.ndarray) -> float:
    """How far (m) the farthest of `points` lies outside the convex hull of `vertices`."""
    hull = ConvexHull(vertices)
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
    return float(max(0.0, (np.asarray(points) @ normals.T + offsets).max(axis=1).max()))


def convex(vertices: np.ndarray):
    """coal.Convex hull of a point set (n × 3, m)."""
    vector = coal.StdVec_Vec3s()
    for point in np.asarray(vertices, dtype=float):
        vector.append(point)
    return coal.Convex.convexHull(vector, False, "")


def mesh_points(item: pin.GeometryObject) -> np.ndarray | None:
    """The vertices (n × 3, m, in the geometry's own frame) of a mesh geometry object, else None. Pinocchio
    applies the URDF's mesh scale when it loads a mesh (ergoCub's are in mm, scale 0.001): the vertices
    are in metres already, and `meshScale` must not be applied again."""
    shape = item.geometry
    if isinstance(shape, coal.ConvexBase):
        return np.asarray(shape.points(), dtype=float)
    if hasattr(shape, "vertices") and callable(shape.vertices):
        return np.asarray(shape.vertices(), dtype=float)
    return None


def complete_collision(root: Fields, model: pin.Model, collision: pin.GeometryModel,
                       visual: pin.GeometryModel) -> pin.GeometryModel:
    """A copy of `collision` with the visual hulls described in the module docstring added.
    `collision_from_visual` (table `root`) lists link names or shell patterns; a pattern that matches
    no link with a visual mesh is a SpecError."""
    patterns = root.string_list("collision_from_visual", [])
    links = {item.parentFrame: model.frames[item.parentFrame].name for item in visual.geometryObjects
             if mesh_points(item) is not None}
    for pattern in patterns:
        if not fnmatch.filter(links.values(), pattern):
            raise root.error("collision_from_visual", f"no link with a visual mesh matches {pattern!r} "
                                                      f"(links with meshes: {', '.join(sorted(links.values()))})")
    covered = {item.parentFrame for item in collision.geometryObjects}
    wanted = {frame for frame, name in links.items()
              if frame not in covered or any(fnmatch.fnmatchcase(name, p) for p in patterns)}
    out = pin.GeometryModel()
    for item in collision.geometryObjects:
        out.addGeometryObject(pin.GeometryObject(item))
    for item in visual.geometryObjects:
        if item.parentFrame not in wanted:
            continue
        points = mesh_points(item)
        if points is None or len(points) < 4:
            continue
        hull = convex(cached_hull_vertices(points))
        out.addGeometryObject(pin.GeometryObject(item.name + HULL_SUFFIX, item.parentJoint, item.parentFrame,
                                                 pin.SE3(item.placement), hull))
    return out
