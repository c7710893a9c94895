"""Geometry types shared by every stage: convex polytopes, ellipsoids, quaternion conversion.

numpy/scipy only. Positions are in metres; unless a docstring says otherwise, in the world frame
(z up, x the walking direction).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

#: Default tolerance (m) of containment tests.
CONTAINS_TOL = 1e-9


def frozen_array(values, shape_tail: tuple[int, ...] | None = None) -> np.ndarray:
    """A read-only float64 copy of `values` (so frozen dataclasses really are frozen)."""
    array = np.array(values, dtype=float)
    if shape_tail is not None and array.shape[1:] != shape_tail:
        raise ValueError(f"expected shape (n, {shape_tail}), got {array.shape}")
    array.setflags(write=False)
    return array


def normalize_halfspaces(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale each row of `A x <= b` to a unit normal, so that `b - A x` is a distance in metres."""
    norms = np.linalg.norm(A, axis=1)
    return A / norms[:, None], b / norms


#: Largest inscribed-ball radius (m) chebyshev_ball reports: an unbounded set gets this one.
CHEBYSHEV_CAP = 1e3


def chebyshev_ball(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest ball inside `A x <= b` (radius < 0: the set is empty).

    One LP (HiGHS): maximise r subject to a_i·x + r ||a_i|| <= b_i. The radius is capped at
    CHEBYSHEV_CAP so that unbounded sets still return a finite answer.
    """
    dim = A.shape[1]
    norms = np.linalg.norm(A, axis=1)
    cost = np.zeros(dim + 1)
    cost[-1] = -1.0
    result = linprog(
        cost,
        A_ub=np.hstack([A, norms[:, None]]),
        b_ub=b,
        bounds=[(None, None)] * dim + [(None, CHEBYSHEV_CAP)],
        method="highs",
    )
    if result.status != 0:
        return np.full(dim, np.nan), -np.inf
    return result.x[:dim], float(result.x[-1])


@dataclass(frozen=True, eq=False)
class Polytope:
    """A bounded convex polytope `{x : A x <= b}` in R^3 with unit-norm rows of A.

    V-rep (`vertices`) and `volume` are computed on first use and cached.
    """

    A: np.ndarray
    b: np.ndarray

    def __post_init__(self):
        A = np.asarray(self.A, dtype=float)
        b = np.asarray(self.b, dtype=float).reshape(-1)
        if A.ndim != 2 or A.shape[0] != b.shape[0]:
            raise ValueError(f"A {A.shape} and b {b.shape} do not match")
        A, b = normalize_halfspaces(A, b)
        object.__setattr__(self, "A", frozen_array(A))
        object.__setattr__(self, "b", frozen_array(b))

    @classmethod
    def from_vertices(cls, points) -> "Polytope":
        """Convex hull of `points` (n×3). Raises ValueError when the hull is not full-dimensional."""
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 4:
            raise ValueError("need at least 4 points in 3-D")
        try:
            hull = ConvexHull(points)
        except QhullError as error:
            raise ValueError("the points do not span a 3-D volume (flat or degenerate hull)") from error
        if hull.volume < 1e-12:
            raise ValueError("the points do not span a 3-D volume (flat or degenerate hull)")
        A, b = merge_coplanar(hull.equations[:, :3], -hull.equations[:, 3])
        polytope = cls(A, b)
        object.__setattr__(polytope, "vertices", frozen_array(points[hull.vertices]))
        return polytope

    @classmethod
    def box(cls, lower, upper) -> "Polytope":
        """The axis-aligned box lower <= x <= upper."""
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        eye = np.eye(3)
        return cls(np.vstack([eye, -eye]), np.concatenate([upper, -lower]))

    @property
    def dim(self) -> int:
        return self.A.shape[1]

    def contains(self, points, tol: float = CONTAINS_TOL) -> np.ndarray | bool:
        """Whether each point (n×3, or a single 3-vector) satisfies A x <= b + tol."""
        points = np.asarray(points, dtype=float)
        inside = np.all(points @ self.A.T <= self.b + tol, axis=-1)
        return bool(inside) if points.ndim == 1 else inside

    def violation(self, points) -> np.ndarray:
        """Largest constraint violation (m, >= 0) of each point; 0 inside."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        return np.maximum(np.max(points @ self.A.T - self.b, axis=1), 0.0)

    @cached_property
    def chebyshev(self) -> tuple[np.ndarray, float]:
        """(centre, radius) of the largest inscribed ball."""
        return chebyshev_ball(self.A, self.b)

    @cached_property
    def vertices(self) -> np.ndarray:
        """Vertices (k×3) of the polytope; empty (0×3) when it has no interior."""
        centre, radius = self.chebyshev
        if not radius > 1e-9:
            return frozen_array(np.zeros((0, self.dim)))
        halfspaces = np.hstack([self.A, -self.b[:, None]])
        try:
            points = HalfspaceIntersection(halfspaces, centre).intersections
        except QhullError:
            return frozen_array(np.zeros((0, self.dim)))
        return frozen_array(points[ConvexHull(points).vertices])

    @cached_property
    def volume(self) -> float:
        """Volume in m^3 (0 for a polytope without interior)."""
        if len(self.vertices) <= self.dim:
            return 0.0
        try:
            return float(ConvexHull(self.vertices).volume)
        except QhullError:
            return 0.0

    def faces(self) -> tuple[np.ndarray, np.ndarray]:
        """Triangle mesh (vertices k×3, faces f×3 int) of the boundary, for drawing."""
        vertices = np.asarray(self.vertices)
        if len(vertices) < 4:
            return vertices, np.zeros((0, 3), dtype=np.int32)
        hull = ConvexHull(vertices)
        return vertices, outward_faces(vertices, hull).astype(np.int32)

    def inflated(self, margin: float) -> "Polytope":
        """Every face pushed out by `margin` (m): a superset of the Minkowski sum with a ball. Its
        largest inscribed ball, when this one's is known, is that ball grown by `margin` (the rows
        have unit norm, so the same centre is optimal), not another LP."""
        grown = Polytope(self.A, self.b + margin)
        if "chebyshev" in self.__dict__:
            centre, radius = self.chebyshev
            if radius > -np.inf:
                object.__setattr__(grown, "chebyshev", (centre, min(radius + margin, CHEBYSHEV_CAP)))
        return grown

    def intersection(self, other: "Polytope") -> "Polytope":
        return Polytope(np.vstack([self.A, other.A]), np.concatenate([self.b, other.b]))


def merge_coplanar(A: np.ndarray, b: np.ndarray, decimals: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Drop repeated half-spaces (qhull returns one per triangle of a flat face)."""
    A, b = normalize_halfspaces(A, b)
    _, keep = np.unique(np.round(np.hstack([A, b[:, None]]), decimals), axis=0, return_index=True)
    keep = np.sort(keep)
    return A[keep], b[keep]


def outward_faces(vertices: np.ndarray, hull: ConvexHull) -> np.ndarray:
    """Hull triangles with indices into `vertices`, wound counter-clockwise seen from outside."""
    faces = hull.simplices.copy()
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    flip = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    return faces


@dataclass(frozen=True, eq=False)
class Ellipsoid:
    """The ellipsoid `{C u + d : ||u|| <= 1}` with C symmetric positive definite (m)."""

    C: np.ndarray
    d: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "C", frozen_array(self.C))
        object.__setattr__(self, "d", frozen_array(self.d))

    @property
    def volume(self) -> float:
        return float(4.0 / 3.0 * np.pi * np.linalg.det(self.C))

    def contains(self, points, tol: float = CONTAINS_TOL) -> np.ndarray | bool:
        points = np.asarray(points, dtype=float)
        u = np.linalg.solve(self.C, (points - self.d).T).T
        inside = np.linalg.norm(np.atleast_2d(u), axis=1) <= 1.0 + tol
        return bool(inside[0]) if points.ndim == 1 else inside

    def support(self, directions: np.ndarray) -> np.ndarray:
        """max over the ellipsoid of a·x for each row a of `directions`: ||C a|| + a·d."""
        return np.linalg.norm(directions @ self.C, axis=1) + directions @ self.d


def quat_wxyz_from_xyzw(quat_xyzw) -> np.ndarray:
    """Pinocchio (x, y, z, w) → viser (w, x, y, z). The one conversion between the two conventions."""
    x, y, z, w = np.asarray(quat_xyzw, dtype=float)
    return np.array([w, x, y, z])
