"""A scene's free space on a voxel grid: paths between two points at a frame's clearance, and the
narrowest passage between them when there is none.

The grid samples the polyhedral clearance φ(p) = min over obstacles of max over their faces of
(a·p − b) (unit normals, m) at voxel centres inside the domain. A point is outside every obstacle
grown by r (`Scene.inflated(r)`, the scene IRIS sees for a frame of clearance r) exactly when
φ(p) > r, so the grid's free voxels at r are points where IRIS may seed. Voxels connect to their
6 face neighbours; paths prefer room (an edge costs its length × (1 + ROOM / (φ − r)), so a path
keeps to the middle of a doorway rather than hugging a jamb). The grid resolves passages whose
free width (opening minus twice the clearance) is at least one voxel.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .scene import Scene

#: Voxel edge (m).
STEP = 0.04
#: Room (m) at which an edge costs twice its length (see the module docstring).
ROOM = 0.05
#: Start and goal snap to the nearest free voxel within this many voxels.
SNAP = 2
#: The path search looks first in the box around start and goal grown by this much (m).
MARGIN = 0.6


@dataclass(frozen=True, eq=False)
class ClearanceGrid:
    """φ (m) at the centres `origin + step * index` of a (nx, ny, nz) voxel grid over the domain."""

    origin: np.ndarray
    step: float
    phi: np.ndarray

    def centre(self, flat: np.ndarray | int) -> np.ndarray:
        """World point(s) (m) of flat voxel index(es)."""
        return self.origin + self.step * np.column_stack(np.unravel_index(np.atleast_1d(flat), self.phi.shape)).astype(float)

    def snap(self, point: np.ndarray, free: np.ndarray) -> int | None:
        """Flat index of the free voxel nearest `point` within SNAP voxels, or None."""
        centre = np.round((np.asarray(point, dtype=float) - self.origin) / self.step).astype(int)
        ranges = [np.arange(max(c - SNAP, 0), min(c + SNAP, n - 1) + 1) for c, n in zip(centre, self.phi.shape)]
        candidates = np.stack(np.meshgrid(*ranges, indexing="ij"), axis=-1).reshape(-1, 3)
        candidates = candidates[free[tuple(candidates.T)]]
        if len(candidates) == 0:
            return None
        distance = np.linalg.norm(self.origin + self.step * candidates - point, axis=1)
        return int(np.ravel_multi_index(tuple(candidates[np.argmin(distance)]), self.phi.shape))


@lru_cache(maxsize=16)
def clearance_grid(scene: Scene, step: float = STEP) -> ClearanceGrid:
    """φ of the scene's own (not inflated) obstacles on a grid of `step` m inside its domain
    (a·p is separable over the grid's axes: one outer sum per face)."""
    lower, upper = scene.domain_bounds
    counts = np.maximum(np.floor((upper - lower) / step).astype(int), 1)
    origin = lower + 0.5 * (upper - lower - step * (counts - 1))
    x, y, z = (origin[k] + step * np.arange(counts[k]) for k in range(3))
    phi = np.full(tuple(counts), np.inf)
    for obstacle in scene.obstacles:
        outside = np.full(tuple(counts), -np.inf)
        for (ax, ay, az), offset in zip(obstacle.A, obstacle.b):
            face = (ax * x - offset)[:, None, None] + (ay * y)[None, :, None] + (az * z)[None, None, :]
            np.maximum(outside, face, out=outside)
        np.minimum(phi, outside, out=phi)
    return ClearanceGrid(origin=origin, step=float(step), phi=phi)


def _graph(phi: np.ndarray, clearance: float, step: float):
    """Voxels with φ > clearance and their face-neighbour edges (costs as in the module docstring)
    as a scipy CSR graph over flat indices of `phi`."""
    free = phi > clearance
    index = np.arange(free.size).reshape(free.shape)
    rows, cols, weights = [], [], []
    for axis in range(3):
        head, tail = [slice(None)] * 3, [slice(None)] * 3
        head[axis], tail[axis] = slice(None, -1), slice(1, None)
        both = free[tuple(head)] & free[tuple(tail)]
        room = np.minimum(phi[tuple(head)], phi[tuple(tail)])[both] - clearance
        rows.append(index[tuple(head)][both])
        cols.append(index[tuple(tail)][both])
        weights.append(step * (1.0 + ROOM / room))
    shape = (free.size, free.size)
    return coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=shape).tocsr()


def _search(grid: ClearanceGrid, box: tuple[slice, ...], clearance: float, start, goal) -> np.ndarray | None:
    """Cheapest voxel path from start to goal among the free voxels of `box` (index slices)."""
    phi = grid.phi[box]
    free = phi > clearance
    corner = np.array([s.start for s in box])
    sub = ClearanceGrid(origin=grid.origin + grid.step * corner, step=grid.step, phi=phi)
    source, target = sub.snap(start, free), sub.snap(goal, free)
    if source is None or target is None:
        return None
    if source == target:
        return sub.centre(source)
    _, previous = dijkstra(_graph(phi, clearance, grid.step), directed=False, indices=source, return_predecessors=True)
    if previous[target] < 0:
        return None
    chain = [target]
    while chain[-1] != source:
        chain.append(int(previous[chain[-1]]))
    return sub.centre(np.array(chain[::-1]))


def free_path(scene: Scene, clearance: float, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """Voxel centres (n × 3, m) of a path from near `start` to near `goal` that keeps `clearance`
    from every obstacle, or None when the grid's free space does not connect them. Searched first
    in the box around both points grown by MARGIN (fast), then in the whole domain."""
    grid = clearance_grid(scene)
    points = np.vstack([start, goal])
    lower = np.floor((points.min(axis=0) - MARGIN - grid.origin) / grid.step).astype(int)
    upper = np.ceil((points.max(axis=0) + MARGIN - grid.origin) / grid.step).astype(int) + 1
    box = tuple(slice(max(lo, 0), min(hi, n)) for lo, hi, n in zip(lower, upper, grid.phi.shape))
    whole = tuple(slice(0, n) for n in grid.phi.shape)
    path = _search(grid, box, clearance, start, goal)
    if path is None and box != whole:
        path = _search(grid, whole, clearance, start, goal)
    return path


@dataclass(frozen=True)
class Bottleneck:
    """Where a path from start to goal is narrowest when it is as wide as the scene allows:
    `clearance` (m) is the largest clearance at which the grid connects them (0 when it never
    does, e.g. the goal is walled in), `point` (m) a voxel of that path with exactly that room."""

    clearance: float
    point: np.ndarray | None


def narrowest_passage(scene: Scene, clearance: float, start: np.ndarray, goal: np.ndarray) -> Bottleneck:
    """For two points that the free space at `clearance` does not connect (both free at it): the
    bottleneck of the widest path between them (bisection over the grid's φ values below it)."""
    grid = clearance_grid(scene)
    levels = np.append(np.unique(grid.phi[(grid.phi > 0) & (grid.phi < clearance)]), clearance)

    def connected(level: float) -> bool:
        free = grid.phi > level
        labels, _ = ndimage.label(free)
        source, target = grid.snap(start, free), grid.snap(goal, free)
        return source is not None and target is not None and labels.flat[source] == labels.flat[target]

    low, high = -1, len(levels) - 1   # connected above levels[low] (or above 0), not above levels[high]
    if not connected(0.0):
        return Bottleneck(clearance=0.0, point=None)
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (middle, high) if connected(levels[middle]) else (low, middle)
    level = 0.0 if low < 0 else float(levels[low])
    path = free_path(scene, level, start, goal)
    phi = grid.phi.flat[np.ravel_multi_index(tuple(np.round((path - grid.origin) / grid.step).astype(int).T), grid.phi.shape)]
    return Bottleneck(clearance=float(np.min(phi)), point=path[int(np.argmin(phi))])
