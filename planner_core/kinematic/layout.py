"""Region sequencing and the index layout of the paper's Fig. 3.

All frames share one discretisation: point 0 is the start and segment j owns points
s_j+1 … s_j+n_j (its last point lies at the segment's end). Edge e joins points e−1 and e and is
assigned, per frame, one region that must hold both of its end points.

Per frame, a boundary's position is *known* at the start, after a segment in which the frame moves
to a target, and after a fixed segment that began at a known position. Between consecutive known
positions (a *leg*) the frame follows the shortest path over its region graph; the regions of a leg
are spread over the edges of its free and motion segments, so a motion frame that crosses k regions
makes its segment have at least k points. Fixed frames repeat their position; free frames are
variables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..errors import InfeasibleError
from ..frames import FRAMES
from ..sequence import PlannedSequence
from .regions import FrameRegions, connect


@dataclass(frozen=True)
class Leg:
    frame: str
    first_segment: int        # segments first_segment … last_segment
    last_segment: int
    start: np.ndarray
    goal: np.ndarray | None   # None: trailing leg with no later target (stays in one region)
    regions: tuple[int, ...]  # region path (indices into the frame's own list)


@dataclass(frozen=True, eq=False)
class FrameLayout:
    """`edge_regions[e-1]` is the frame's region (global id) for edge e; `known[i]` fixes point i;
    each tuple of `equal` lists points that must coincide (a fixed segment)."""

    frame: str
    edge_regions: tuple[int, ...]
    known: Mapping[int, np.ndarray]
    equal: tuple[tuple[int, ...], ...]


@dataclass(frozen=True, eq=False)
class Layout:
    points_per_segment: tuple[int, ...]
    frames: Mapping[str, FrameLayout]

    @property
    def segment_start(self) -> tuple[int, ...]:
        """s_j: index of the point at the start of segment j (and s_S, the last point)."""
        return tuple(int(v) for v in np.concatenate([[0], np.cumsum(self.points_per_segment)]))

    @property
    def points(self) -> int:
        return int(sum(self.points_per_segment)) + 1


def known_positions(planned: PlannedSequence, frame: str) -> list[np.ndarray | None]:
    """Position of `frame` at every segment boundary when the sequence fixes it, else None."""
    known: list[np.ndarray | None] = [np.asarray(planned.start[frame])]
    for j, segment in enumerate(planned.sequence.segments):
        role = segment.role(frame)
        if role == "motion":
            known.append(np.asarray(planned.targets[j][frame]))
        elif role == "fixed" and known[-1] is not None:
            known.append(known[-1])
        else:
            known.append(None)
    return known


def frame_legs(planned: PlannedSequence, frame: str, regions: FrameRegions, attempts: int) -> list[Leg]:
    """Split the frame's timeline into legs and find each leg's region path."""
    known = known_positions(planned, frame)
    boundaries = [b for b, position in enumerate(known) if position is not None]
    legs: list[Leg] = []
    count = len(planned.sequence.segments)
    for a, b in zip(boundaries, boundaries[1:] + [None]):
        if b is None:
            if a == count:
                break
            last = legs[-1].regions[-1] if legs else deepest(regions, known[a])
            legs.append(Leg(frame, a, count - 1, known[a], None, (last,)))
            continue
        if b == a:
            continue
        start, goal = known[a], known[b]
        previous = legs[-1].regions[-1] if legs else None
        if np.allclose(start, goal) and all(planned.sequence.segments[j].role(frame) == "fixed" for j in range(a, b)):
            region = previous if previous is not None and previous in regions.containing(start) else deepest(regions, start)
            path = (region,)
        else:
            path = tuple(connect(regions, start, goal, attempts, segment=b - 1))
            if previous is not None and path[0] != previous and previous in regions.containing(start):
                path = (previous,) + path if previous not in path else path[path.index(previous):]
        legs.append(Leg(frame, a, b - 1, start, goal, path))
    return legs


def deepest(regions: FrameRegions, point: np.ndarray) -> int:
    """The region holding `point` with the most room around it."""
    holding = regions.containing(point)
    if not holding:
        raise InfeasibleError("region sequencing", detail=f"no IRIS region of {regions.frame} holds its point "
                                                          f"{np.round(point, 3).tolist()} (at the domain's edge?)")
    return max(holding, key=lambda i: float(np.min(regions.regions[i].b - regions.regions[i].A @ point)))


def build_layout(planned: PlannedSequence, legs: Mapping[str, list[Leg]], region_offset: Mapping[str, int]) -> Layout:
    """Points per segment and each frame's edge regions, constraints on known and fixed points."""
    segments = planned.sequence.segments
    movable = lambda frame, j: segments[j].role(frame) != "fixed"  # noqa: E731
    counts: list[int] = []
    for j in range(len(segments)):
        need = 1
        for frame, frame_legs_ in legs.items():
            for leg in frame_legs_:
                if leg.last_segment == j and leg.goal is not None:
                    earlier = sum(counts[i] for i in range(leg.first_segment, j) if movable(frame, i))
                    need = max(need, len(leg.regions) - earlier)
        counts.append(need)
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(int)

    frames = {}
    for frame in FRAMES:
        edge_regions = [0] * int(starts[-1])
        for leg in legs[frame]:
            edges = list(range(starts[leg.first_segment] + 1, starts[leg.last_segment + 1] + 1))
            moving = [e for e in edges if movable(frame, leg_segment(starts, e))]
            spread = spread_regions(len(moving), leg.regions)
            assignment = dict(zip(moving, spread))
            current = leg.regions[0]
            for e in edges:
                current = assignment.get(e, current)
                edge_regions[e - 1] = region_offset[frame] + current
        known = {0: np.asarray(planned.start[frame])}
        equal = []
        for j, segment in enumerate(segments):
            role = segment.role(frame)
            if role == "motion":
                known[int(starts[j + 1])] = np.asarray(planned.targets[j][frame])
            elif role == "fixed":
                equal.append(tuple(range(int(starts[j]), int(starts[j + 1]) + 1)))
        frames[frame] = FrameLayout(frame=frame, edge_regions=tuple(edge_regions), known=known, equal=tuple(equal))
    return Layout(points_per_segment=tuple(counts), frames=frames)


def leg_segment(starts: np.ndarray, edge: int) -> int:
    return int(np.searchsorted(starts, edge, side="left")) - 1


def spread_regions(edges: int, regions: tuple[int, ...]) -> list[int]:
    """Assign k regions in order over `edges` edges (k <= edges), evenly: a frame free for several
    segments before its target moves through its regions during all of them, not only the last."""
    k = len(regions)
    return [regions[min(k - 1, (e * k) // edges)] for e in range(edges)]
