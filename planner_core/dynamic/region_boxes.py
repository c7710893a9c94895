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
    point = np.asarray(point, dtype=float)
    slack = np.maximum(b - A @ point, 0.0)
    half = min(MAX_EXTENT, float(np.min(slack / np.maximum(np.abs(A).sum(axis=1), 1e-12))))
    lo, hi = point - half, point + half
    for axis, side in FACE_ORDER:
        worst = np.maximum(A * lo, A * hi).sum(axis=1)           # max of each row over the box
        room = b - worst
        rate = A[:, axis] * side                                 # growth of each row per metre pushed
        pushing = rate > 1e-12
        step = float(np.min(room[pushing] / rate[pushing])) if np.any(pushing) else np.inf
        limit = MAX_EXTENT - (hi[axis] - point[axis] if side > 0 else point[axis] - lo[axis])
        step = max(0.0, min(step, limit))
        if side > 0:
            hi[axis] += step
        else:
            lo[axis] -= step
    return lo, hi


def frame_boxes(kin_plan, frame: str, times: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Per time (s), the box of `frame` inside the region of its Bézier piece at that time; None
    when the plan's pieces carry no regions (a synthetic plan)."""
    trajectory = kin_plan.trajectories[frame]
    if not all(0 <= p.region < len(kin_plan.regions) for p in trajectory.pieces):
        return None
    points = trajectory.position(times)
    lo, hi = np.empty_like(points), np.empty_like(points)
    for k, (t, point) in enumerate(zip(times, points)):
        piece = next((p for p in trajectory.pieces if p.t0 - 1e-9 <= t <= p.t1 + 1e-9), trajectory.pieces[-1])
        region = kin_plan.regions[piece.region]
        lo[k], hi[k] = box_in_polytope(region.A, region.b, point)
    return lo, hi
