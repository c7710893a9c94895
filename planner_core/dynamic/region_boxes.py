"""Axis-aligned boxes inside the kinematic plan's IRIS regions, for a native collision barrier.

At time t every planned frame's Bézier reference lies in the region of its current piece, grown
against the obstacles inflated by that frame's clearance radius. A box [lo, hi] inside that region
and around the reference is a set of plain bounds on the frame's world position, which Crocoddyl
expresses natively (ResidualModelFrameTranslation + ActivationModelQuadraticBarrier): no Python in
the solver loop, unlike a coal-distance residual (0.5–1.3 s per FDDP iteration on the G1 crossing).

`box_in_polytope` grows the box greedily: first the largest cube centred on the point, then each of
the six faces pushed out as far as the polytope allows, in the order ±z, ±x, ±y (vertical room
first: stepping over a sill or ducking is vertical). Every step keeps the box inside, exactly: a box
is inside {x: A x <= b} iff for every row, Σ_k max(a_k lo_k, a_k hi_k) <= b.
"""

from __future__ import annotations

import numpy as np

#: Largest half-extent (m) a box face is pushed to: beyond it the barrier would never act anyway.
MAX_EXTENT = 0.5
#: Order in which the faces are pushed out: (axis, +1 upper face / -1 lower face).
FACE_ORDER = ((2, 1), (2, -1), (0, 1), (0, -1), (1, 1), (1, -1))


def box_in_polytope(A: np.ndarray, b: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of an axis-aligned box inside {x: A x <= b} that contains `point` (which must be
    inside). A point on the boundary gives a box that is flat along the blocking rows."""
    lo, hi = boxes_in_polytope(A, b, np.asarray(point, dtype=float)[None, :])
    return lo[0], hi[0]


def boxes_in_polytope(A: np.ndarray, b: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """box_in_polytope for every row of `points` (n × 3) at once: (lo, hi), each n × 3."""
    points = np.asarray(points, dtype=float)
    slack = np.maximum(b[None, :] - points @ A.T, 0.0)                          # n × rows
    half = np.minimum(MAX_EXTENT, np.min(slack / np.maximum(np.abs(A).sum(axis=1), 1e-12), axis=1))
    lo, hi = points - half[:, None], points + half[:, None]
    for axis, side in FACE_ORDER:
        worst = np.maximum(A[None] * lo[:, None, :], A[None] * hi[:, None, :]).sum(axis=2)   # max of each row over each box
        room = b[None, :] - worst
        rate = A[:, axis] * side                                 # growth of each row per metre pushed
        pushing = rate > 1e-12
        step = np.min(room[:, pushing] / rate[pushing], axis=1) if np.any(pushing) else np.full(len(points), np.inf)
        grown = hi[:, axis] - points[:, axis] if side > 0 else points[:, axis] - lo[:, axis]
        step = np.maximum(0.0, np.minimum(step, MAX_EXTENT - grown))
        if side > 0:
            hi[:, axis] += step
        else:
            lo[:, axis] -= step
    return lo, hi


def frame_boxes(kin_plan, frame: str, times: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Per time (s), the box of `frame` inside the region of its Bézier piece at that time; None
    when the plan's pieces carry no regions (a synthetic plan)."""
    trajectory = kin_plan.trajectories[frame]
    if not all(0 <= p.region < len(kin_plan.regions) for p in trajectory.pieces):
        return None
    points = trajectory.position(times)
    pieces = [next((i for i, p in enumerate(trajectory.pieces) if p.t0 - 1e-9 <= t <= p.t1 + 1e-9), len(trajectory.pieces) - 1)
              for t in times]
    lo, hi = np.empty_like(points), np.empty_like(points)
    for index in set(pieces):
        rows = np.flatnonzero(np.array(pieces) == index)
        region = kin_plan.regions[trajectory.pieces[index].region]
        lo[rows], hi[rows] = boxes_in_polytope(region.A, region.b, points[rows])
    return lo, hi
