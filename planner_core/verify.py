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
#: Continuity tolerance at a junction of two pieces: position (m), velocity (m/s), acceleration (m/s²).
JUNCTION_TOL = (1e-6, 1e-4, 1e-2)
#: Fastest and most accelerated a planned frame may be (m/s, m/s²), any frame: a humanoid's torso,
#: knee, ankle or hand. The packaged sequences' plans reach 0.66 m/s and 1.4 m/s², and their junctions
#: jump by 1e-11 or less (bench/motion_limits.py prints them).
MAX_SPEED = 2.0
MAX_ACCELERATION = 10.0


def de_casteljau(control_points: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of the Bézier curve at parameters s (vectorised over s)."""
    points = np.repeat(np.asarray(control_points, dtype=float)[None], len(s), axis=0)
    s = s[:, None, None]
    while points.shape[1] > 1:
        points = (1.0 - s) * points[:, :-1] + s * points[:, 1:]
    return points[:, 0]


def hodograph(control_points: np.ndarray, duration: float) -> np.ndarray:
    """Control points of the time derivative of a Bézier piece lasting `duration` (s)."""
    points = np.asarray(control_points, dtype=float)
    return (len(points) - 1) * np.diff(points, axis=0) / duration


def derivative_pieces(pieces, order: int) -> list:
    """(t0, t1, control points of the order-th time derivative) per piece."""
    out = []
    for piece in pieces:
        points = np.asarray(piece.control_points, dtype=float)
        for _ in range(order):
            points = hodograph(points, piece.t1 - piece.t0) if len(points) > 1 else np.zeros((1, 3))
        out.append((piece.t0, piece.t1, points))
    return out


def junction_jumps(pieces) -> tuple[float, float, float]:
    """Largest jump of position, velocity and acceleration where consecutive pieces meet."""
    jumps = []
    for order in range(3):
        ends = derivative_pieces(pieces, order)
        jumps.append(max((float(np.linalg.norm(a[2][-1] - b[2][0])) for a, b in zip(ends, ends[1:])), default=0.0))
    return tuple(jumps)


def time_gaps(pieces, duration: float) -> float:
    """Largest gap (s) in the pieces' cover of [0, duration]: their start, junctions and end."""
    gaps = [abs(pieces[0].t0), abs(pieces[-1].t1 - duration)]
    gaps += [abs(b.t0 - a.t1) for a, b in zip(pieces, pieces[1:])]
    return max(gaps)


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


def motion_checks(pieces, duration: float, times: np.ndarray, index: np.ndarray, frame: str) -> list[Check]:
    """The curve covers [0, duration] without gaps, is continuous in position, velocity and
    acceleration, and stays within MAX_SPEED and MAX_ACCELERATION (sampled with the positions)."""
    position, velocity, acceleration = junction_jumps(pieces)
    speeds = []
    for order in (1, 2):
        derivative = derivative_pieces(pieces, order)
        worst = 0.0
        for k in np.unique(index):
            t0, t1, points = derivative[k]
            s = np.clip((times[index == k] - t0) / (t1 - t0), 0.0, 1.0)
            worst = max(worst, float(np.max(np.linalg.norm(de_casteljau(points, s), axis=1), initial=0.0)))
        speeds.append(worst)
    return [
        Check.at_most("pieces cover the plan", time_gaps(pieces, duration), 1e-9, frame=frame),
        Check.at_most("continuous position", position, JUNCTION_TOL[0], frame=frame),
        Check.at_most("continuous velocity", velocity, JUNCTION_TOL[1], frame=frame),
        Check.at_most("continuous acceleration", acceleration, JUNCTION_TOL[2], frame=frame),
        Check.at_most("speed within limit", speeds[0], MAX_SPEED, "m/s", frame=frame),
        Check.at_most("acceleration within limit", speeds[1], MAX_ACCELERATION, "m/s²", frame=frame),
    ]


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
        checks += motion_checks(pieces, plan.duration, times, index, frame)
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
