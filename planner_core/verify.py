"""Independent checks of a plan, sampled at 1 kHz.

Deliberately shares nothing with the OCP builders beyond the geometry types and the robot: curves
are evaluated here by de Casteljau's algorithm (the planner uses Bernstein matrices), regions,
obstacles and reach polytopes are tested point by point, so a bug in a constraint builder shows up
as a failed check instead of being repeated.
"""

from __future__ import annotations

import numpy as np

from .checks import Check, Report
from .frames import KNEE_OF
from .geometry import Polytope

SAMPLE_RATE_HZ = 1000.0
#: Tolerances (m): containment, link stretch, target and stillness.
CONTAINMENT_TOL = 1e-5
LINK_TOL = 1e-3
TARGET_TOL = 1e-3
STILL_TOL = 1e-3


def de_casteljau(control_points: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of the Bézier curve at parameters s (vectorised over s)."""
    points = np.repeat(np.asarray(control_points, dtype=float)[None], len(s), axis=0)
    s = s[:, None, None]
    while points.shape[1] > 1:
        points = (1.0 - s) * points[:, :-1] + s * points[:, 1:]
    return points[:, 0]


def sample_frame(pieces, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions of a frame at `times` and the piece index used for each."""
    ends = np.array([p.t1 for p in pieces])
    index = np.minimum(np.searchsorted(ends, times, side="left"), len(pieces) - 1)
    positions = np.zeros((len(times), 3))
    for k in np.unique(index):
        mask = index == k
        piece = pieces[k]
        s = np.clip((times[mask] - piece.t0) / (piece.t1 - piece.t0), 0.0, 1.0)
        positions[mask] = de_casteljau(piece.control_points, s)
    return positions, index


def penetration(points: np.ndarray, polytope: Polytope, margin: float) -> np.ndarray:
    """How deep (m) each point lies inside the polytope grown by `margin` (0 outside)."""
    depth = np.min(polytope.b + margin - points @ polytope.A.T, axis=1)
    return np.maximum(depth, 0.0)


def verify_kinematic(plan, scene, robot, reach: dict[str, Polytope]) -> Report:
    """Sample every curve at 1 kHz and check regions, obstacles, reach, links, targets, stillness."""
    times = np.arange(0.0, plan.duration, 1.0 / SAMPLE_RATE_HZ)
    times = np.append(times, plan.duration)
    samples = {f: sample_frame(tr.pieces, times) for f, tr in plan.trajectories.items()}
    checks: list[Check] = []
    for frame, (points, index) in samples.items():
        pieces = plan.trajectories[frame].pieces
        outside = 0.0
        for k in np.unique(index):
            region = plan.regions[pieces[k].region]
            excess = np.max(points[index == k] @ region.A.T - region.b, axis=1)
            outside = max(outside, float(np.max(excess, initial=0.0)))
        checks.append(Check.at_most("inside its region", outside, CONTAINMENT_TOL, frame=frame))
        clearance = float(robot.clearance[frame])
        deepest, culprit = 0.0, ""
        for obstacle in scene.obstacles:
            depth = float(np.max(penetration(points, obstacle.polytope, clearance), initial=0.0))
            if depth > deepest:
                deepest, culprit = depth, obstacle.name
        checks.append(Check.at_most("clear of inflated obstacles", deepest, CONTAINMENT_TOL, culprit, frame))
        if frame != "T":
            relative = points - samples["T"][0]
            polytope = reach[frame]
            excess = float(np.max(relative @ polytope.A.T - polytope.b, initial=0.0))
            checks.append(Check.at_most("inside its reach polytope", max(excess, 0.0), CONTAINMENT_TOL, frame=frame))
    for foot, knee in KNEE_OF.items():
        stretch = np.linalg.norm(samples[foot][0] - samples[knee][0], axis=1) - robot.knee_foot_length[foot]
        checks.append(Check.at_most("knee-foot within link", float(max(np.max(stretch), 0.0)), LINK_TOL, frame=foot))
    boundaries = plan.sequence.times
    for frame in plan.trajectories:
        worst_target, worst_still = 0.0, 0.0
        points = samples[frame][0]
        for j, segment in enumerate(plan.sequence.segments):
            in_segment = (times >= boundaries[j]) & (times <= boundaries[j + 1])
            if segment.role(frame) == "motion":
                end = sample_frame(plan.trajectories[frame].pieces, np.array([boundaries[j + 1]]))[0][0]
                worst_target = max(worst_target, float(np.linalg.norm(end - plan.planned.targets[j][frame])))
            elif segment.role(frame) == "fixed":
                moved = np.linalg.norm(points[in_segment] - points[in_segment][0], axis=1)
                worst_still = max(worst_still, float(np.max(moved, initial=0.0)))
        start_error = float(np.linalg.norm(points[0] - plan.planned.start[frame]))
        checks.append(Check.at_most("starts at the standing pose", start_error, TARGET_TOL, frame=frame))
        checks.append(Check.at_most("targets reached", worst_target, TARGET_TOL, frame=frame))
        checks.append(Check.at_most("still while fixed", worst_still, STILL_TOL, frame=frame))
    return Report(tuple(checks))
