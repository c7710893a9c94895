"""Reach polytopes: for each planned frame f other than T, a polytope H_f (x_f − x_T) <= d_f holding the
positions of f relative to the torso frame's origin (m, world axes, base at identity) over the joint
ranges, and their on-disk cache.

Fit (measured in bench/reach.py): sample configurations uniformly within the joint limits, whiten the
relative positions (volume ratios are affine invariant, so thin knee shells become round), take their
convex hull, then choose at most `planes` supporting half-spaces among the hull's facet planes and a
uniform set of directions: start from the 6 axis planes and repeatedly add the plane that cuts the most
volume off the current polytope (exact volumes), then swap planes while that shrinks the volume. Each
plane's offset is the samples' support value plus `margin` × the samples' width along its normal, which
covers the sparse extremes that 10^4 samples miss.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from .cache import user_cache_dir, writable
from .errors import SpecError
from .frames import FRAMES, REACH_FRAMES
from .geometry import Polytope, chebyshev_ball
from .robot import Robot

#: Bump when the fit changes, so that old caches are rebuilt.
FIT_VERSION = "1"
#: Offset margin as a fraction of the samples' width along each plane normal (measured: 99.7-100 % of
#: fresh samples inside at a volume ratio of 1.15-1.25, against 98.6-99 % without it).
MARGIN = 0.02
#: Candidate directions besides the hull's facet normals (a Fibonacci sphere in whitened coordinates).
EXTRA_DIRECTIONS = 500
#: Candidates whose exact cut volume is evaluated at each greedy step (the deepest cuts).
CANDIDATES_PER_STEP = 40
SWAP_ROUNDS = 1


@dataclass(frozen=True)
class ReachQuality:
    """How well a polytope holds a point set: fraction inside, farthest point outside (m), and
    polytope volume / volume of the points' convex hull."""

    inside: float
    max_outside: float
    volume_ratio: float


def reach_polytopes(robot: Robot, rebuild: bool = False) -> dict[str, Polytope]:
    """The reach polytopes of `robot`, from the cache when it matches the profile and model files."""
    if not rebuild:
        cached = load_cached(robot)
        if cached is not None:
            return cached
    polytopes = build_reach(robot)
    save_cache(robot, polytopes)
    return polytopes


def build_reach(robot: Robot, seed: int | None = None) -> dict[str, Polytope]:
    """Fit the reach polytopes to `robot.reach.samples` random configurations (seed: profile's by default)."""
    seed = robot.reach.seed if seed is None else seed
    points = reach_samples(robot, robot.reach.samples, seed)
    polytopes = {}
    for frame, relative in points.items():
        try:
            polytopes[frame] = fit_polytope(relative, robot.reach.planes)
        except ValueError as error:
            raise SpecError(robot.profile_path, f"frames.{frame}", f"cannot fit its reach polytope: {error}") from None
    return polytopes


def reach_samples(robot: Robot, count: int, seed: int) -> dict[str, np.ndarray]:
    """Positions (count × 3, m) of each non-torso planned frame minus the torso frame's, world axes,
    for `count` configurations uniform within the joint limits with the base at identity."""
    rng = np.random.default_rng(seed)
    data = robot.create_data()
    positions = {frame: np.empty((count, 3)) for frame in FRAMES}
    for i, q in enumerate(robot.random_configurations(count, rng)):
        for frame, xyz in robot.frame_positions(q, data).items():
            positions[frame][i] = xyz
    return {frame: positions[frame] - positions["T"] for frame in REACH_FRAMES}


def fit_polytope(points: np.ndarray, planes: int, margin: float = MARGIN) -> Polytope:
    """At most `planes` half-spaces holding `points` (n × 3), chosen to minimise the volume (see module doc)."""
    centre = points.mean(axis=0)
    eigenvalues, eigenvectors = np.linalg.eigh(np.cov(points.T))
    if eigenvalues[0] < 1e-12:
        raise ValueError("the frame does not move in three dimensions relative to the torso")
    whiten = eigenvectors @ np.diag(eigenvalues ** -0.5) @ eigenvectors.T
    white = (points - centre) @ whiten.T
    hull = ConvexHull(white)
    normals = np.vstack([np.eye(3), -np.eye(3), hull.equations[:, :3], fibonacci_sphere(EXTRA_DIRECTIONS)])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    support = (white[hull.vertices] @ normals.T).max(axis=0)
    chosen = _choose_planes(normals, support, planes)
    A = normals[chosen] @ whiten
    b = support[chosen] + A @ centre
    projections = points @ A.T
    width = projections.max(axis=0) - projections.min(axis=0)
    return Polytope(A, b + margin * width)


def fibonacci_sphere(count: int) -> np.ndarray:
    """`count` nearly uniform unit vectors (count × 3)."""
    i = np.arange(count) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / count)
    azimuth = np.pi * (1.0 + 5.0 ** 0.5) * i
    return np.c_[np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]


def _choose_planes(normals: np.ndarray, support: np.ndarray, planes: int) -> list[int]:
    """Greedy exact-volume selection of candidate planes, then swaps that shrink the volume."""
    chosen = list(range(6))  # the axis planes: a bounded start
    while len(chosen) < planes:
        best = _best_cut(normals, support, chosen)
        if best is None:
            break
        chosen.append(best[0])
    volume = _polytope_hull(normals[chosen], support[chosen]).volume
    for _ in range(SWAP_ROUNDS):
        improved = False
        for position in range(len(chosen)):
            others = chosen[:position] + chosen[position + 1:]
            best = _best_cut(normals, support, others)
            if best is None or best[0] == chosen[position]:
                continue
            candidate, cut, volume_without = best
            if volume_without - cut < volume * (1.0 - 1e-6):
                chosen = others[:position] + [candidate] + others[position:]
                volume = volume_without - cut
                improved = True
        if not improved:
            break
    return chosen


def _polytope_hull(A: np.ndarray, b: np.ndarray) -> ConvexHull | None:
    """Convex hull of the vertices of {A x <= b}; None when it is unbounded or empty."""
    if not _bounded(A):
        return None
    centre, radius = chebyshev_ball(A, b)
    if not radius > 1e-9:
        return None
    try:
        return ConvexHull(HalfspaceIntersection(np.hstack([A, -b[:, None]]), centre).intersections)
    except QhullError:
        return None


def _bounded(A: np.ndarray) -> bool:
    """{A x <= b} is bounded iff the normals positively span R^3: the origin is inside their hull."""
    try:
        hull = ConvexHull(A)
    except QhullError:
        return False
    return bool(np.all(hull.equations[:, 3] < -1e-9))


def _best_cut(normals, support, chosen) -> tuple[int, float, float] | None:
    """(candidate, volume it cuts off, current volume) for the candidate cutting the most volume off
    the polytope of `chosen`; None when that polytope is unbounded or nothing can be cut."""
    hull = _polytope_hull(normals[chosen], support[chosen])
    if hull is None:
        return None
    vertices = hull.points
    depth = vertices @ normals.T - support
    deepest = np.argsort(-depth.max(axis=0))[:CANDIDATES_PER_STEP]
    deepest = deepest[depth[:, deepest].max(axis=0) > 1e-9]
    if len(deepest) == 0:
        return None
    edges = np.unique(np.sort(np.vstack([hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]],
                                         hull.simplices[:, [0, 2]]]), axis=1), axis=0)
    cuts = [_cut_volume(vertices, edges, depth[:, k]) for k in deepest]
    best = int(np.argmax(cuts))
    return int(deepest[best]), float(cuts[best]), float(hull.volume)


def _cut_volume(vertices: np.ndarray, edges: np.ndarray, depth: np.ndarray) -> float:
    """Volume of the part of conv(vertices) where depth > 0 (depth affine, given at the vertices).

    The part is the hull of the vertices beyond the plane and the points where hull edges (including
    triangulation diagonals, whose crossings lie inside the cut face) cross it.
    """
    beyond = depth > 1e-12
    crossing = beyond[edges[:, 0]] != beyond[edges[:, 1]]
    i, j = edges[crossing, 0], edges[crossing, 1]
    t = depth[i] / (depth[i] - depth[j])
    points = np.vstack([vertices[beyond], vertices[i] + t[:, None] * (vertices[j] - vertices[i])])
    if len(points) < 4:
        return 0.0
    try:
        return float(ConvexHull(points).volume)
    except QhullError:
        return 0.0


# ----------------------------------------------------------------------------------------------
# Quality


def reach_quality(polytope: Polytope, points: np.ndarray) -> ReachQuality:
    """Containment of `points` (n × 3), Euclidean distance of the farthest one outside, tightness."""
    outside = points[~polytope.contains(points, tol=1e-9)]
    distances = [_distance_to(polytope, p) for p in outside]
    return ReachQuality(
        inside=1.0 - len(outside) / len(points),
        max_outside=max(distances, default=0.0),
        volume_ratio=polytope.volume / ConvexHull(points).volume,
    )


def _distance_to(polytope: Polytope, point: np.ndarray) -> float:
    """Euclidean distance (m) from `point` to the polytope (SLSQP projection)."""
    result = minimize(
        lambda x: 0.5 * np.sum((x - point) ** 2),
        polytope.chebyshev[0],
        jac=lambda x: x - point,
        constraints=[{"type": "ineq", "fun": lambda x: polytope.b - polytope.A @ x, "jac": lambda x: -polytope.A}],
        method="SLSQP",
    )
    return float(np.linalg.norm(result.x - point))


# ----------------------------------------------------------------------------------------------
# Cache: <profile folder>/<profile stem>.reach.npz, else $XDG_CACHE_HOME/mcplan (~/.cache/mcplan)


def cache_key(robot: Robot) -> str:
    """Hash of the fit version and of the profile and model files (URDF, SRDF) the robot was loaded from."""
    return hashlib.sha256(f"mcplan-reach-{FIT_VERSION}-{robot.source_digest}".encode()).hexdigest()


def cache_paths(robot: Robot) -> tuple[Path, Path]:
    """(next to the profile, user cache folder) locations of the robot's cache file."""
    name = f"{Path(robot.profile_path).stem}.reach.npz"
    return Path(robot.profile_path).parent / name, user_cache_dir() / name


def load_cached(robot: Robot) -> dict[str, Polytope] | None:
    """The cached polytopes whose key matches the robot's profile and model, else None."""
    key = cache_key(robot)
    for path in cache_paths(robot):
        if not path.is_file():
            continue
        try:
            with np.load(path, allow_pickle=False) as stored:
                if str(stored["key"]) != key:
                    continue
                return {f: Polytope(stored[f"A_{f}"], stored[f"b_{f}"]) for f in REACH_FRAMES}
        except (OSError, KeyError, ValueError):
            continue
    return None


def save_cache(robot: Robot, polytopes: dict[str, Polytope]) -> Path:
    """Write the cache next to the profile, or to the user cache folder when that is not writable."""
    arrays = {"key": np.array(cache_key(robot))}
    for frame, polytope in polytopes.items():
        arrays[f"A_{frame}"], arrays[f"b_{frame}"] = polytope.A, polytope.b
    for path in cache_paths(robot):
        if writable(path.parent):
            path.parent.mkdir(parents=True, exist_ok=True)
            temporary = path.with_name(path.name + ".tmp.npz")
            np.savez(temporary, **arrays)
            os.replace(temporary, path)
            return path
    raise SpecError(robot.profile_path, "<cache>", f"no writable cache folder ({', '.join(str(p.parent) for p in cache_paths(robot))})")
