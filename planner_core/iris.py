"""IRIS in 3-D (Deits & Tedrake 2015): large convex obstacle-free regions grown from seed points.

Alternates (a) one separating hyperplane per obstacle, at the obstacle's closest point in the
current ellipsoid's metric (obstacles already cut off by an earlier plane are skipped), and (b) the
maximum-volume ellipsoid inscribed in the resulting polytope (planner_core.mvie). The domain box
always bounds the region. Stops when the ellipsoid's volume grows by less than
`IrisOptions.relative_growth`, or after `IrisOptions.iterations` alternations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
from scipy.optimize import nnls

from .errors import SpecError
from .geometry import Ellipsoid, Polytope, chebyshev_ball, frozen_array
from .mvie import barrier_weight, inscribed_ellipsoid
from .scene import Scene, check_seed


#: MVIE warm starts: the previous ellipsoid scaled to START_SCALE of the room to the nearest plane
#: (well inside, so that Newton is not throttled by the barrier), first barrier weight.
START_SCALE = 0.85
STEP_START_WEIGHT = 1e-2


@dataclass(frozen=True)
class IrisOptions:
    """Settings of one IRIS run (defaults follow Drake's IrisOptions where they overlap)."""

    #: Cap on hyperplane/ellipsoid alternations.
    iterations: int = 30
    #: Stop when the ellipsoid volume grows by less than this fraction in one alternation.
    relative_growth: float = 0.02
    #: Obstacles are grown by this margin (m) first: the region keeps this clearance from them.
    clearance: float = 0.0
    #: Radius (m) of the ball around the seed that starts the alternation.
    initial_radius: float = 1e-3
    #: Duality gap of the final ellipsoid (bound on log det error, i.e. relative volume error).
    ellipsoid_gap: float = 1e-6
    #: Duality gap of the ellipsoids of intermediate alternations (only steer the next planes).
    step_gap: float = 1e-3

    def __post_init__(self):
        if self.iterations < 1:
            raise ValueError(f"IrisOptions.iterations must be at least 1, got {self.iterations}")
        for name in ("relative_growth", "initial_radius", "ellipsoid_gap", "step_gap"):
            if not getattr(self, name) > 0:
                raise ValueError(f"IrisOptions.{name} must be positive, got {getattr(self, name)}")
        if not self.clearance >= 0:
            raise ValueError(f"IrisOptions.clearance must be non-negative, got {self.clearance}")


@dataclass(frozen=True, eq=False)
class Region:
    """A convex obstacle-free region `{x : A x <= b}` (world frame, m) and its inscribed ellipsoid.

    `C`, `d` describe the ellipsoid {C u + d : ||u|| <= 1} that IRIS maximised inside the region.
    """

    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    d: np.ndarray
    seed: np.ndarray
    iterations: int
    clearance: float = 0.0

    @cached_property
    def polytope(self) -> Polytope:
        return Polytope(self.A, self.b)

    @property
    def ellipsoid(self) -> Ellipsoid:
        return Ellipsoid(self.C, self.d)

    @property
    def volume(self) -> float:
        """Volume of the region (m^3)."""
        return self.polytope.volume

    @property
    def vertices(self) -> np.ndarray:
        return self.polytope.vertices

    @property
    def chebyshev_center(self) -> np.ndarray:
        return self.polytope.chebyshev[0]

    def contains(self, points, tol: float = 1e-9):
        return self.polytope.contains(points, tol)


@dataclass(frozen=True, eq=False)
class _ObstacleSet:
    """Obstacles that touch the domain, stacked for vectorised tests."""

    names: tuple[str, ...]
    A: tuple[np.ndarray, ...]
    b: tuple[np.ndarray, ...]
    vertices: np.ndarray      # all vertices, obstacle after obstacle
    starts: np.ndarray        # index of each obstacle's first vertex in `vertices`


@lru_cache(maxsize=64)
def _obstacle_set(scene: Scene) -> _ObstacleSet:
    lower, upper = scene.domain_bounds
    kept = [
        o for o in scene.obstacles
        if len(o.vertices) and np.all(o.vertices.min(axis=0) < upper) and np.all(o.vertices.max(axis=0) > lower)
    ]
    counts = [len(o.vertices) for o in kept]
    return _ObstacleSet(
        names=tuple(o.name for o in kept),
        A=tuple(o.A for o in kept),
        b=tuple(o.b for o in kept),
        vertices=np.vstack([o.vertices for o in kept]) if kept else np.zeros((0, 3)),
        starts=np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int) if kept else np.zeros(0, int),
    )


def least_distance_point(G: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """argmin ||y|| s.t. G y >= h, by Lawson & Hanson's LDP-through-NNLS; None if infeasible."""
    E = np.vstack([G.T, h[None, :]])
    f = np.zeros(E.shape[0])
    f[-1] = 1.0
    u, _ = nnls(E, f)
    r = E @ u - f
    if abs(r[-1]) < 1e-12:
        return None
    return -r[:-1] / r[-1]


def separating_planes(C: np.ndarray, d: np.ndarray, obstacles: _ObstacleSet) -> tuple[np.ndarray, np.ndarray]:
    """One hyperplane per obstacle not yet excluded, nearest obstacle (ellipsoid metric) first.

    In ball coordinates y = C^-1 (x - d) the closest obstacle point y* is a least-distance problem;
    the plane through x* = C y* + d with normal C^-1 y* (the metric's gradient) touches the scaled
    ellipsoid through x* and keeps the whole obstacle on its far side.
    """
    if len(obstacles.names) == 0:
        return np.zeros((0, 3)), np.zeros(0)
    W = np.linalg.inv(C)
    ball = (obstacles.vertices - d) @ W
    nearest_vertex = np.minimum.reduceat((ball * ball).sum(axis=1), obstacles.starts)
    excluded = np.zeros(len(obstacles.names), dtype=bool)
    normals, offsets = [], []
    for j in np.argsort(nearest_vertex):
        if excluded[j]:
            continue
        A_j, b_j = obstacles.A[j], obstacles.b[j]
        y = least_distance_point(-A_j @ C, A_j @ d - b_j)
        if y is None:  # numerically empty obstacle: nothing to separate
            excluded[j] = True
            continue
        x_star = C @ y + d
        normal = W @ y
        normal /= np.linalg.norm(normal)
        offset = normal @ x_star
        normals.append(normal)
        offsets.append(offset)
        excluded |= np.minimum.reduceat(obstacles.vertices @ normal, obstacles.starts) >= offset - 1e-12
    return np.array(normals), np.array(offsets)


def _seed_clearance(seed: np.ndarray, obstacles: _ObstacleSet) -> tuple[float, str]:
    """Euclidean distance (m) from the seed to the nearest obstacle, and that obstacle's name."""
    best, name = np.inf, ""
    for A_j, b_j, obstacle_name in zip(obstacles.A, obstacles.b, obstacles.names):
        y = least_distance_point(-A_j, A_j @ seed - b_j)
        if y is not None and np.linalg.norm(y) < best:
            best, name = float(np.linalg.norm(y)), obstacle_name
    return best, name


def _scaled_inside(C: np.ndarray, d: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """C scaled about d until the ellipsoid nearly touches A x <= b: a strictly inside MVIE start.

    Growing the previous ellipsoid (not only shrinking it) saves the Newton steps that would
    otherwise inflate a millimetre-sized start ball.
    """
    reach = np.linalg.norm(A @ C, axis=1)
    room = b - A @ d
    return C * (START_SCALE * float(np.min(room / reach)))


def _axis_chord_start(point: np.ndarray, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A cheap, roomy MVIE start: the diagonal ellipsoid on the polytope's axis chords through
    `point`, centred at their midpoints and scaled to fit (saves Newton steps over a tiny ball)."""
    centre = point.copy()
    half = np.zeros(3)
    for axis in range(3):
        room = b - A @ centre
        rate = A[:, axis]
        upper = np.min(room[rate > 1e-12] / rate[rate > 1e-12])
        lower = np.max(room[rate < -1e-12] / rate[rate < -1e-12])
        centre[axis] += 0.5 * (upper + lower)
        half[axis] = 0.5 * (upper - lower)
    return _scaled_inside(np.diag(half), centre, A, b), centre


def grow_region(scene: Scene, seed, options: IrisOptions | None = None) -> Region:
    """Grow one IRIS region around `seed` (world frame, m) in `scene`'s domain.

    The region always holds the seed: an alternation whose planes would cut it off is not taken.
    Raises SpecError when the seed is outside the domain, inside an obstacle (inflated by the
    clearance), or on one.
    """
    options = options or IrisOptions()
    seed = np.asarray(seed, dtype=float)
    grown = scene.inflated(float(options.clearance))
    check_seed(grown, seed, where="grow_region", field="seed")
    obstacles = _obstacle_set(grown)
    domain_A, domain_b = grown.domain.A, grown.domain.b
    room = float(np.min(domain_b - domain_A @ seed))
    if room < 1e-6:
        raise SpecError("grow_region", "seed", f"seed {np.round(seed, 4).tolist()} lies on the domain boundary: move it inside")
    radius = min(options.initial_radius, 0.5 * room)
    distance, nearest = _seed_clearance(seed, obstacles)
    if distance < 1e-6:
        raise SpecError("grow_region", "seed", f"seed {np.round(seed, 4).tolist()} lies on obstacle {nearest!r}")
    radius = min(radius, 0.5 * distance)

    C, d = radius * np.eye(3), seed.copy()
    volume = np.linalg.det(C)
    A = b = None
    for iteration in range(1, options.iterations + 1):
        normals, offsets = separating_planes(C, d, obstacles)
        if A is not None and len(offsets) and np.any(normals @ seed > offsets):
            # the ellipsoid drifted so far that the next planes would cut the seed off: keep the
            # previous region, which holds it (the first one always does)
            iteration -= 1
            break
        A = np.vstack([domain_A, normals]) if len(offsets) else domain_A
        b = np.concatenate([domain_b, offsets]) if len(offsets) else domain_b
        C0, d0 = _axis_chord_start(d, A, b) if iteration == 1 else (_scaled_inside(C, d, A, b), d)
        # to step_gap only (these ellipsoids just steer the next planes), from a moderate barrier
        # weight: starting at the final weight from an uncentred point costs hundreds of steps
        result = inscribed_ellipsoid(A, b, C0, d0, gap=options.step_gap, start_mu=STEP_START_WEIGHT)
        C, d = result.C, result.d
        new_volume = np.linalg.det(C)
        growth = new_volume / volume - 1.0
        volume = new_volume
        if growth < options.relative_growth:
            break
    final = inscribed_ellipsoid(A, b, C, d, gap=options.ellipsoid_gap, start_mu=barrier_weight(options.step_gap, len(b)))
    return Region(
        A=frozen_array(A), b=frozen_array(b), C=frozen_array(final.C), d=frozen_array(final.d),
        seed=frozen_array(seed), iterations=iteration, clearance=float(options.clearance),
    )


@dataclass(frozen=True)
class RegionGraph:
    """Which regions overlap, and how deeply: `depth[(i, j)]` (i < j) is the Chebyshev radius (m)
    of the intersection of regions i and j, present only when it exceeds the graph's `min_depth`."""

    size: int
    depth: dict = field(default_factory=dict)
    min_depth: float = 0.0

    def neighbours(self, i: int) -> list[int]:
        return sorted({j for (a, c) in self.depth for j in (a, c) if i in (a, c) and j != i})

    def overlap(self, i: int, j: int) -> float:
        """Depth of the intersection of i and j (−inf when they do not overlap beyond min_depth)."""
        return self.depth.get((min(i, j), max(i, j)), -np.inf)


def overlap_ball(a: Region, b: Region) -> tuple[np.ndarray, float]:
    """Chebyshev centre and radius (m) of a ∩ b; radius < 0 when they are disjoint."""
    lower = np.maximum(a.vertices.min(axis=0), b.vertices.min(axis=0))
    upper = np.minimum(a.vertices.max(axis=0), b.vertices.max(axis=0))
    if np.any(lower > upper + 1e-9):  # bounding boxes apart: no LP needed
        return 0.5 * (lower + upper), -np.inf
    return chebyshev_ball(np.vstack([a.A, b.A]), np.concatenate([a.b, b.b]))


def region_graph(regions, min_depth: float = 0.0, memo: dict | None = None) -> RegionGraph:
    """Pairwise intersections of `regions` (exact LPs, after a bounding-box pre-test).

    `memo` maps (id(a), id(b)) to overlap_ball results, so a caller that keeps its Region objects
    (the live planner) pays each LP once.
    """
    memo = {} if memo is None else memo
    depth = {}
    for i in range(len(regions)):
        for j in range(i + 1, len(regions)):
            key = (id(regions[i]), id(regions[j]))
            if key not in memo:
                memo[key] = overlap_ball(regions[i], regions[j])
            radius = memo[key][1]
            if radius > min_depth:
                depth[(i, j)] = radius
    return RegionGraph(size=len(regions), depth=depth, min_depth=min_depth)
