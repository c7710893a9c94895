"""The kinematic stage's result: one piecewise-Bézier trajectory per planned frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..bezier import evaluate
from ..iris import Region
from ..sequence import MotionSequence, PlannedSequence
from .solvers import SolveStatus


#: Where a seed came from: placed by the planner, the environment's [[seeds]], the sequence's.
AUTO, SCENE, SEQUENCE = "auto", "scene", "sequence"
ORIGINS = (AUTO, SCENE, SEQUENCE)


@dataclass(frozen=True, eq=False)
class PlacedSeed:
    """A seed that got its own region: `point` (world m), `origin` (one of ORIGINS) and `region`,
    its region's index (into the frame's list while planning, into KinematicPlan.regions after)."""

    frame: str
    point: np.ndarray
    origin: str
    region: int


@dataclass(frozen=True, eq=False)
class BezierPiece:
    """Position of one frame on [t0, t1] (s), Bernstein control points (n+1 × 3, world m),
    kept inside region `region` (index into KinematicPlan.regions)."""

    t0: float
    t1: float
    region: int
    control_points: np.ndarray

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def derivative(self, t, order: int = 0) -> np.ndarray:
        s = np.clip((np.atleast_1d(np.asarray(t, dtype=float)) - self.t0) / self.duration, 0.0, 1.0)
        return evaluate(self.control_points, s, order, self.duration)


@dataclass(frozen=True, eq=False)
class FrameTrajectory:
    """Pieces of one frame, consecutive in time (C2 where the OCP joined them)."""

    frame: str
    pieces: tuple[BezierPiece, ...]

    def _piece_indices(self, t: np.ndarray) -> np.ndarray:
        ends = np.array([p.t1 for p in self.pieces])
        return np.minimum(np.searchsorted(ends, t, side="left"), len(self.pieces) - 1)

    def derivative(self, t, order: int = 0) -> np.ndarray:
        """Position (order 0), velocity (1) or acceleration (2) at times t (s): shape (len(t), 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros((len(t), 3))
        index = self._piece_indices(t)
        for k in np.unique(index):
            mask = index == k
            out[mask] = self.pieces[k].derivative(t[mask], order)
        return out

    def position(self, t) -> np.ndarray:
        return self.derivative(t, 0)

    def velocity(self, t) -> np.ndarray:
        return self.derivative(t, 1)


@dataclass(frozen=True, eq=False)
class KinematicPlan:
    """Everything the kinematic stage decided, with the numbers that prove it.

    `frame_regions[f]` lists the region ids grown for frame f (against obstacles inflated by its
    clearance); every piece of f refers to one of them. `timings_s` has the stage timings (s)
    ("iris", "polygonal", "bezier", "total") and, of the OCP stages, the part spent inside the
    solver ("polygonal_solver", "bezier_solver"; the rest is building and canonicalising); a warm
    re-plan has polygonal 0 and no polygonal_solver. `solvers` says which solver produced each OCP
    ("CLARABEL", or "SCS" when the fallback was needed; solvers.KEPT for a reused OCP (7)). A plan
    exists only when every OCP was solved: `status` is OPTIMAL.
    `seeds` are the seeds that got their own region: the scene's, the sequence's and those the
    planner placed automatically to connect a frame's legs.
    """

    robot: str
    environment: str
    sequence: MotionSequence
    planned: PlannedSequence
    regions: tuple[Region, ...]
    frame_regions: Mapping[str, tuple[int, ...]]
    trajectories: Mapping[str, FrameTrajectory]
    timings_s: Mapping[str, float]
    solvers: Mapping[str, str]
    status: SolveStatus = SolveStatus.OPTIMAL
    seeds: tuple[PlacedSeed, ...] = ()

    @property
    def duration(self) -> float:
        return float(self.sequence.times[-1])
