"""Independent geometric checks of a dynamic plan's contacts and clearance (part of verify_dynamic).

Two geometries, both posed with Pinocchio at the knots and every knots.SAMPLE_SPACING_S between them:
- the robot's collision geometry (collision_shapes.robot_shapes, what the planner avoids with): every
  link keeps `clearance_margin` from every obstacle, but the links in contact with what they touch
  (a foot's links on the obstacle it stands on, a holding hand's links on the obstacle it holds,
  from the knot before the contact begins to the knot after it ends), which may not go deeper than
  TOL_CONTACT_DEPTH into it;
- the visual meshes, each as its own convex hull (coal, not decimated; never used by the planner):
  no link deeper than TOL_VISUAL_DEPTH in an obstacle or below an unbounded floor surface, and every
  hand that carries force within TOL_HAND_GAP of the obstacle it pushes on.
And for hands with a contact patch (robot.hand_patches), at the knots of their contacts but the one
where they let go: the patch on
the surface's plane (TOL_PATCH_HEIGHT) and its outward normal against the surface's (TOL_PALM_ANGLE).
"""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin

from .checks import Check
from .collision_shapes import obstacle_shapes, robot_shapes
from .knots import SAMPLE_SPACING_S, along
from .robot.joints import moved_by
from .scene import Surface
from .surfaces import surface_obstacle

#: Least distance (m) of every link not in contact from every obstacle (the dynamic stage's collision
#: barrier acts below collision.margin, 2 cm by default).
CLEARANCE_MARGIN = 0.01
TOL_CONTACT_DEPTH = 0.005    # m a link in contact may be inside what it touches (collision geometry)
TOL_VISUAL_DEPTH = 0.005     # m any visual hull may be inside an obstacle or below the floor
TOL_HAND_GAP = 0.01          # m between a force-carrying hand's visual hull and what it pushes on
TOL_PATCH_HEIGHT = 0.005     # m between a hand's contact patch and its surface's plane
TOL_PALM_ANGLE = math.radians(15.0)   # rad between the patch's normal and the surface's, reversed
#: A hand "carries force" above this normal force (N).
CARRYING_FORCE = 1.0


def _visual_hulls(robot):
    """(joint, placement, coal.Convex, name) per visual mesh: each mesh's own convex hull."""
    out = []
    for obj in robot.visual_model.geometryObjects:
        if int(obj.parentJoint) == 0 or not isinstance(obj.geometry, coal.BVHModelBase):
            continue
        mesh = obj.geometry.clone()
        mesh.buildConvexHull(True, "Qt")
        out.append((int(obj.parentJoint), pin.SE3(obj.placement), mesh.convex, obj.name))
    return out


def _distances(shape, placement: pin.SE3, obstacles) -> list[tuple[str, float]]:
    """(obstacle name, coal's signed distance (m)) from `shape` at world `placement` to each obstacle."""
    request, identity = coal.DistanceRequest(), coal.Transform3s()
    transform = coal.Transform3s(placement.rotation, placement.translation)
    return [(name, float(coal.distance(shape, transform, obstacle, identity, request, coal.DistanceResult())))
            for name, obstacle in obstacles]


def _contacts_at(spans, scene, time, knots: np.ndarray | None = None):
    """{frame: Surface} of the contacts active at `time`; with `knots`, a contact counts from the knot
    before its t0 to the knot after its t1 (the approach and the leaving, where a link must come
    closer than any clearance to touch)."""
    out = {}
    for span in spans:
        t0, t1 = span["t0"], span["t1"]
        if knots is not None:
            t0 = float(knots[max(int(np.searchsorted(knots, t0 - 1e-9)) - 1, 0)])
            t1 = float(knots[min(int(np.searchsorted(knots, t1 + 1e-9)), len(knots) - 1)])
        if t0 - 1e-9 <= time <= t1 + 1e-9:
            out[span["frame"]] = Surface(span.get("surface", ""), np.asarray(span["point"], dtype=float),
                                         np.asarray(span["normal"], dtype=float))
    return out


def _touching(robot, model, scene, contacts) -> set[tuple[int, int]]:
    """(joint, obstacle index) pairs in contact: a frame's links (the subtree of its contact frame's
    joint) with the obstacle whose face or top its surface lies on."""
    pairs = set()
    for frame, surface in contacts.items():
        obstacles = [surface_obstacle(scene, surface)]
        if frame in ("LF", "RF"):   # a sole on the sill's top: the sill, and any obstacle reaching that plane
            level = float(surface.point @ surface.normal) - 1e-3
            obstacles += [i for i, o in enumerate(scene.obstacles) if np.max(o.vertices @ surface.normal) >= level
                          and np.min(o.vertices @ surface.normal) < level]
        for j in moved_by(model, robot.contact_frame_id(frame)):
            pairs.update((j, i) for i in obstacles if i is not None)
    return pairs


def contact_checks(robot, scene, model: pin.Model, t: np.ndarray, q: np.ndarray, spans, forces,
                   clearance_margin: float = CLEARANCE_MARGIN) -> list[Check]:
    """The checks of the module docstring (none without obstacles but the patch checks)."""
    data = model.createData()
    obstacles = obstacle_shapes(scene)
    floors = [s for s in scene.surfaces if surface_obstacle(scene, s) is None]
    collision = [(s.joint, s.placement, s.shape, s.name) for s in robot_shapes(robot)]
    visual = _visual_hulls(robot)
    hand_joints = {h: moved_by(model, robot.contact_frame_id(h)) for h in ("LH", "RH")}
    clear, clear_at = math.inf, ""
    contact_depth, contact_at = 0.0, ""
    visual_depth, visual_at = 0.0, ""
    hand_gap, gap_at = 0.0, ""
    for time, configuration in along(model, t, q, SAMPLE_SPACING_S):
        pin.forwardKinematics(model, data, configuration)
        contacts = _contacts_at(spans, scene, time)
        touching = _touching(robot, model, scene, _contacts_at(spans, scene, time, t))
        k = int(np.argmin(np.abs(t - time)))
        for joint, placement, shape, name in collision:
            M = data.oMi[joint] * placement
            for index, (obstacle_name, d) in enumerate(_distances(shape, M, obstacles)):
                if (joint, index) in touching:
                    if -d > contact_depth:
                        contact_depth, contact_at = -d, f"{name}/{obstacle_name} at t={time:.3f} s"
                elif d < clear:
                    clear, clear_at = d, f"{name}/{obstacle_name} at t={time:.3f} s"
        gaps = {h: math.inf for h in ("LH", "RH")}
        for joint, placement, shape, name in visual:
            M = data.oMi[joint] * placement
            for index, (obstacle_name, d) in enumerate(_distances(shape, M, obstacles)):
                if -d > visual_depth:
                    visual_depth, visual_at = -d, f"{name}/{obstacle_name} at t={time:.3f} s"
                for hand, surface in contacts.items():
                    if hand in gaps and joint in hand_joints[hand] and index == surface_obstacle(scene, surface):
                        gaps[hand] = min(gaps[hand], d)
            points = np.asarray(shape.points(), dtype=float) @ M.rotation.T + M.translation
            for floor in floors:
                depth = -float(np.min(floor.distance(points)))
                if depth > visual_depth:
                    visual_depth, visual_at = depth, f"{name}/{floor.name} at t={time:.3f} s"
        for hand, gap in gaps.items():
            if hand in contacts and math.isfinite(gap):
                normal_force = float(np.asarray(forces[hand][k][:3]) @ contacts[hand].normal)
                if normal_force > CARRYING_FORCE and gap > hand_gap:
                    hand_gap, gap_at = gap, f"{hand} at t={time:.3f} s ({normal_force:.0f} N)"
    checks = []
    if obstacles:
        checks += [
            Check("clearance", clear >= clearance_margin, clear, clearance_margin,
                  f"min distance (m) of a link not in contact from an obstacle (collision geometry), {clear_at}"),
            Check.at_most("contact_depth", contact_depth, TOL_CONTACT_DEPTH,
                          f"max depth (m) of a link in contact inside what it touches (collision geometry), {contact_at or 'none'}"),
            Check.at_most("hand_gap", hand_gap, TOL_HAND_GAP,
                          f"max gap (m) between a force-carrying hand's visual hull and what it pushes on, {gap_at or 'none'}"),
        ]
    checks.append(Check.at_most("visual_depth", visual_depth, TOL_VISUAL_DEPTH,
                                f"max depth (m) of a visual mesh's hull in an obstacle or below the floor, {visual_at or 'none'}"))
    return checks + patch_checks(robot, model, t, q, spans)


def patch_checks(robot, model: pin.Model, t: np.ndarray, q: np.ndarray, spans) -> list[Check]:
    """Hands with a contact patch: the patch on its surface's plane and facing it, at their contacts' knots."""
    if not robot.hand_patches:
        return []
    data = model.createData()
    height, angle, where_h, where_a = 0.0, 0.0, "", ""
    for span in spans:
        hand = span["frame"]
        if hand not in robot.hand_patches:
            continue
        fid = robot.contact_frame_id(hand)
        point, normal = np.asarray(span["point"], dtype=float), np.asarray(span["normal"], dtype=float)
        # [t0, t1): at t1 the hand lets go (the knot belongs to the next segment, as for no_slip)
        for k in np.flatnonzero((t >= span["t0"] - 1e-9) & ((t < span["t1"] - 1e-9) | (span["t1"] >= t[-1] - 1e-9))):
            pin.framesForwardKinematics(model, data, q[k])
            M = data.oMf[fid]
            h = abs(float((M.translation - point) @ normal))
            a = math.acos(float(np.clip(-M.rotation[:, 2] @ normal, -1.0, 1.0)))
            if h > height:
                height, where_h = h, f"{hand} at t={t[k]:.2f} s"
            if a > angle:
                angle, where_a = a, f"{hand} at t={t[k]:.2f} s"
    return [
        Check.at_most("patch_on_surface", height, TOL_PATCH_HEIGHT,
                      f"max |distance| (m) of a hand's contact patch from its surface's plane, {where_h or 'none'}"),
        Check.at_most("palm_facing", angle, TOL_PALM_ANGLE,
                      f"max angle (rad) between a contact patch's normal and the surface's reversed, {where_a or 'none'}"),
    ]
