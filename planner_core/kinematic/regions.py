"""Seeds and IRIS regions per planned frame, grown until every leg of the frame's path connects.

Each frame's regions are grown against the scene inflated by that frame's clearance radius, from
its start position, each of its targets, the scene's seeds and the sequence's seeds (each of
those gets its own region). When the regions around two consecutive known positions of a frame
are not connected through regions that overlap by at least `min_overlap`, a path between them
through the frame's free space is searched (planner_core.free_space) and seeds are placed along it
wherever it leaves the regions, until the leg connects; when the free space itself does not
connect them, the error names the narrowest point of the widest passage.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from ..errors import InfeasibleError, SpecError, Violation
from ..free_space import STEP, free_path, narrowest_passage
from ..iris import IrisOptions, Region, grow_region, overlap_ball, region_graph
from ..geometry import frozen_array
from ..scene import Scene
from .result import AUTO, PlacedSeed

#: An earlier region is reused for a point within this distance (m) of its seed.
REUSE_RADIUS = 0.1


@dataclass
class FrameRegions:
    """Regions of one frame (mutable while growing; frozen into the plan as region ids).

    `grown` caches regions by seed, `overlaps` the pairwise overlap LPs and `auto` the automatic
    seeds placed per leg (keyed by its last segment), all kept by the planner across re-plans so
    that only moved seeds regrow. `seeds` lists the seeds that got their own region.
    """

    frame: str
    scene: Scene                     # the scene; IRIS inflates it by options.clearance
    options: IrisOptions
    min_overlap: float
    regions: list[Region] = field(default_factory=list)
    grown: dict = field(default_factory=dict)
    overlaps: dict = field(default_factory=dict)
    auto: dict = field(default_factory=dict)
    seeds: list[PlacedSeed] = field(default_factory=list)

    def hold(self, point: np.ndarray) -> bool:
        """Make sure a region holds a start or target point with room to spare: one of this plan's,
        else one grown earlier (so that a target moved a few cm keeps its region and the compiled
        OCPs), else a new one. False if the point is not free."""
        point = np.asarray(point, dtype=float)
        if any(self._deep_inside(r, point) for r in self.regions):
            return True
        earlier = next((r for r in self.grown.values() if self._reusable(r, point)), None)
        if earlier is None:
            return self.add_seed(point)
        self.regions.append(earlier)
        return True

    def add_seed(self, point: np.ndarray, origin: str | None = None) -> bool:
        """Give a seed its own region, grown from exactly that point (cached by point), unless a
        region of this plan was grown from the same point; a seed with an `origin` is listed in
        `seeds`. False if the point is not free."""
        point = np.asarray(point, dtype=float)
        key = tuple(np.round(point, 9))
        if any(tuple(np.round(r.seed, 9)) == key for r in self.regions):
            return True
        if key not in self.grown:
            try:
                self.grown[key] = grow_region(self.scene, point, self.options)
            except SpecError:
                return False
        self.regions.append(self.grown[key])
        if origin is not None:
            self.seeds.append(PlacedSeed(self.frame, frozen_array(point), origin, len(self.regions) - 1))
        return True

    def _deep_inside(self, region: Region, point: np.ndarray) -> bool:
        return bool(np.all(region.A @ point <= region.b - self.min_overlap))

    def _reusable(self, region: Region, point: np.ndarray) -> bool:
        """An earlier region serves a point that it holds and that lies near its seed (a target
        moved by a few cm), or deep inside it. Contact targets sit close to region faces, so
        depth alone would regrow their regions at every move."""
        if not region.contains(point):
            return False
        return self._deep_inside(region, point) or float(np.linalg.norm(region.seed - point)) <= REUSE_RADIUS

    def graph(self):
        return region_graph(self.regions, min_depth=self.min_overlap, memo=self.overlaps)

    def overlap_centre(self, i: int, j: int) -> np.ndarray:
        a, b = self.regions[min(i, j)], self.regions[max(i, j)]
        key = (id(a), id(b))
        if key not in self.overlaps:
            self.overlaps[key] = overlap_ball(a, b)
        return self.overlaps[key][0]

    def containing(self, point: np.ndarray) -> list[int]:
        return [i for i, r in enumerate(self.regions) if np.all(r.A @ point <= r.b + 1e-9)]


def shortest_region_path(frame_regions: FrameRegions, start: np.ndarray, goal: np.ndarray) -> list[int] | None:
    """Dijkstra over the frame's region graph from a region holding `start` to one holding `goal`.

    Nodes are regions; moving from region i to j costs the distance between their Chebyshev centres
    through the centre of their overlap, plus a small toll per transition (prefer fewer regions).
    """
    regions = frame_regions.regions
    sources, goals = frame_regions.containing(start), set(frame_regions.containing(goal))
    if not sources or not goals:
        return None
    graph = frame_regions.graph()
    centres = [r.chebyshev_center for r in regions]
    toll = 0.05
    best = {i: float(np.linalg.norm(centres[i] - start)) for i in sources}
    previous: dict[int, int] = {}
    heap = [(cost, i) for i, cost in best.items()]
    heapq.heapify(heap)
    done = set()
    while heap:
        cost, i = heapq.heappop(heap)
        if i in done:
            continue
        done.add(i)
        if i in goals:
            path = [i]
            while path[-1] in previous:
                path.append(previous[path[-1]])
            return path[::-1]
        for j in graph.neighbours(i):
            portal = frame_regions.overlap_centre(i, j)
            step = np.linalg.norm(portal - centres[i]) + np.linalg.norm(centres[j] - portal) + toll
            if cost + step < best.get(j, np.inf):
                best[j] = cost + step
                previous[j] = i
                heapq.heappush(heap, (cost + step, j))
    return None


def connect(frame_regions: FrameRegions, start: np.ndarray, goal: np.ndarray, attempts: int, segment: int) -> list[int]:
    """Region path from start to goal; when there is none, seeds placed automatically (at most
    `attempts`) along a free-space path between them, first those an earlier plan placed for this
    leg (`FrameRegions.auto`, so that a target moved a few cm keeps its regions)."""
    path = shortest_region_path(frame_regions, start, goal)
    if path is not None:
        return path
    placed = []
    for point in frame_regions.auto.get(segment, ()):
        if len(placed) < attempts and frame_regions.add_seed(point, AUTO):
            placed.append(point)
            path = shortest_region_path(frame_regions, start, goal)
            if path is not None:
                frame_regions.auto[segment] = tuple(placed)
                return path
    if attempts > 0:
        passage = free_path(frame_regions.scene, frame_regions.options.clearance, start, goal)
        if passage is None:
            raise no_passage(frame_regions, start, goal, segment)
        for point in passage:
            if len(placed) >= attempts:
                break
            if any(frame_regions._deep_inside(r, point) for r in frame_regions.regions):
                continue
            if frame_regions.add_seed(point, AUTO):
                placed.append(point)
                path = shortest_region_path(frame_regions, start, goal)
                if path is not None:
                    frame_regions.auto[segment] = tuple(placed)
                    return path
    raise InfeasibleError(
        "region sequencing",
        (Violation(segment=segment, frame=frame_regions.frame, family="no collision-free region path from "
                   f"{np.round(start, 3).tolist()} to {np.round(goal, 3).tolist()} with {len(placed)} automatic seeds",
                   amount=float(np.linalg.norm(goal - start))),),
    )


def no_passage(frame_regions: FrameRegions, start: np.ndarray, goal: np.ndarray, segment: int) -> InfeasibleError:
    """The frame's free space does not connect start and goal: name the narrowest point of the
    widest path between them and how much wider it would have to be."""
    clearance = frame_regions.options.clearance
    bottleneck = narrowest_passage(frame_regions.scene, clearance, start, goal)
    where = ("nowhere: no free path joins them at all" if bottleneck.point is None
             else f"near {tuple(round(float(v), 2) for v in bottleneck.point)}, where it is about {200 * bottleneck.clearance:.0f} cm wide "
             f"(on a {100 * STEP:.0f} cm grid)")
    family = (f"no passage from {np.round(start, 3).tolist()} to {np.round(goal, 3).tolist()} wider than "
              f"{200 * clearance:.0f} cm (twice its clearance); the narrowest point is {where}; too narrow")
    point = None if bottleneck.point is None else tuple(float(v) for v in bottleneck.point)
    return InfeasibleError("region sequencing", (Violation(segment=segment, frame=frame_regions.frame, family=family,
                                                           amount=2 * (clearance - bottleneck.clearance), point=point),))
