"""Figures of a full-body motion, from the knots of a dynamic plan alone: the one source of the dynamic
report's figures and of planner_core.verify_dynamic's checks.

Nothing here uses the solver's models or residuals: friction and centre of pressure come from the
plan's wrenches with the true (circular) cone and the robot profile's sole rectangle, slip from frame
velocities, drift and sole pose (height and tilt against the surface) from placements, clearance from
coal on the robot's collision shapes (planner_core.collision_shapes) at the knots and every
knots.SAMPLE_SPACING_S between them, ends and targets from frame placements.

Knots (PlanKnots): the plan JSON's "dynamic" block. Forces are wrenches on the robot in world axes
about the planned frame's origin (feet [f, m], hands [f]); a contact span holds on [t0, t1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, NamedTuple

import coal
import numpy as np
import pinocchio as pin

from . import ends
from .knots import along
from .frames import FEET, HANDS
from .robot.soles import sole_frames

GRAVITY = 9.81
TIME_TOL = 1e-9   # s: knots within this of a span's ends belong to it
#: N: the least normal force at which a sole's centre of pressure (moment / f_n) is defined. Below it
#: the ratio says nothing (2 N with a 1.9 N·m moment puts it 0.7 m out): the sole counts as unloaded
#: (ContactFigures.unloaded) and its CoP is not taken.
COP_MIN_FORCE = 3.0


@dataclass(frozen=True, eq=False)
class PlanKnots:
    """A dynamic plan's knots (see the module docstring); spans are dicts as in the plan JSON."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    forces: Mapping[str, np.ndarray]
    spans: tuple[Mapping, ...]
    armature: np.ndarray

    @classmethod
    def of(cls, plan) -> "PlanKnots":
        """From a DynamicPlan or its JSON dict."""
        if hasattr(plan, "to_json_dict"):
            plan = plan.to_json_dict()
        return cls(t=np.asarray(plan["t"], dtype=float), q=np.asarray(plan["q"], dtype=float),
                   v=np.asarray(plan["v"], dtype=float), tau=np.asarray(plan["tau"], dtype=float),
                   forces={f: np.asarray(w, dtype=float) for f, w in plan["forces"].items()},
                   spans=tuple(plan["contacts"]), armature=np.asarray(plan.get("armature", []), dtype=float))

    def active(self, frame: str, time: float) -> list[Mapping]:
        """The spans of `frame` holding at `time` (s)."""
        return [s for s in self.spans if s["frame"] == frame and s["t0"] - TIME_TOL <= time <= s["t1"] + TIME_TOL]

    def force(self, frame: str, k: int) -> np.ndarray:
        return self.forces.get(frame, np.zeros((len(self.t), 6 if frame in FEET else 3)))[k]

    def landings(self) -> set[int]:
        """Knots where a contact begins after the start (the step into them holds the impact)."""
        return {k for k in range(len(self.t)) for s in self.spans if s["t0"] > self.t[0] + TIME_TOL and abs(self.t[k] - s["t0"]) < TIME_TOL}


def physical_model(robot, armature: np.ndarray) -> pin.Model:
    """The robot's model with the plan's armature (kg·m² per actuated joint) when it has one."""
    model = pin.Model(robot.model)
    if armature.size:
        values = model.armature.copy()
        values[6:] = armature
        model.armature = values
    return model


class ContactFigures(NamedTuple):
    friction: float       # max(|f_t| - mu f_n, -f_n) / (m g) over contact knots, circular cone
    cop: float            # m: centre of pressure outside the sole rectangle
    slip: float           # m/s: contact point speed over [t0, t1) of its spans (t1 too at the plan's end)
    spin: float           # rad/s: sole angular speed in contact
    free_force: float     # N: largest wrench entry on a frame not in contact
    drift: float          # m: a contact point's distance from where its span began
    drift_where: str
    sole_height: float    # m: sole centre from its surface plane
    sole_tilt: float      # rad: sole normal from its surface normal
    hand_force: float = float("inf")   # N: least normal force of a hand in contact (not at the knot it lets go)
    hand_force_where: str = ""
    unloaded: int = 0                  # knots of a sole in contact (not at its lift-off) below COP_MIN_FORCE
    unloaded_where: str = ""           # the least loaded of them: frame, time, f_n and |moment| about the sole centre


class _Contact(NamedTuple):
    """One frame in contact at one knot."""

    point: np.ndarray     # the contact point (sole centre, hand frame), world (m)
    speed: float          # its speed (m/s)
    spin: float           # rad/s (feet)
    cop: float            # m outside the sole (feet; 0 where unloaded)
    height: float         # m (feet)
    tilt: float           # rad (feet)
    normal_force: float = 0.0   # N along the sole's normal (feet)
    moment: float = 0.0         # N·m: |tangential moment| about the sole centre (feet)


def _foot(robot, data, sole, wrench, span, foot, cop_share: float = 1.0) -> _Contact:
    """A foot in contact: the sole frame on the body that touches (soles.sole_frames); its CoP only
    where it carries at least COP_MIN_FORCE."""
    oMs = data.oMi[sole.joint] * sole.placement
    point, R = oMs.translation, oMs.rotation
    moment = wrench[3:] - np.cross(point - data.oMf[robot.frame_ids[foot]].translation, wrench[:3])   # about the sole centre
    f_local, m_local = R.T @ wrench[:3], R.T @ moment
    cop = 0.0
    if f_local[2] >= COP_MIN_FORCE:
        cop_xy = np.array([-m_local[1], m_local[0]]) / f_local[2]
        cop = float(np.linalg.norm(np.maximum(0.0, np.abs(cop_xy) - cop_share * robot.sole_half_extents[foot])))
    oMi, local = data.oMi[sole.joint], data.v[sole.joint]    # the sole body's velocity, at the sole centre
    angular = oMi.rotation @ local.angular
    velocity = oMi.rotation @ local.linear + np.cross(angular, point - oMi.translation)
    normal = np.asarray(span["normal"], dtype=float)
    return _Contact(point.copy(), float(np.linalg.norm(velocity)), float(np.linalg.norm(angular)), cop,
                    abs(float((point - np.asarray(span["point"], dtype=float)) @ normal)),
                    float(np.arccos(np.clip(R[:, 2] @ normal, -1.0, 1.0))),
                    float(f_local[2]), float(np.linalg.norm(m_local[:2])))


def _hand(robot, model, data, hand) -> _Contact:
    fid = robot.contact_frame_id(hand)        # its contact patch, where its force acts
    speed = float(np.linalg.norm(pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear))
    return _Contact(data.oMf[fid].translation.copy(), speed, 0.0, 0.0, 0.0, 0.0)


def contact_figures(knots: PlanKnots, robot, model: pin.Model, friction_share: float = 1.0,
                    cop_share: float = 1.0) -> ContactFigures:
    """Friction, CoP, slip, drift and sole pose of every contact at every knot (see ContactFigures);
    friction against friction_share × μ, the CoP against cop_share × the sole's half extents."""
    data, soles = model.createData(), sole_frames(robot, model)
    weight = robot.mass * GRAVITY
    worst = dict(friction=0.0, cop=0.0, slip=0.0, spin=0.0, free_force=0.0, sole_height=0.0, sole_tilt=0.0)
    drift, where, starts = 0.0, "", {}      # (frame, span t0) -> contact point at the span's first knot
    hand, unloaded = (float("inf"), ""), []     # unloaded: (f_n, where) of soles below COP_MIN_FORCE
    t = knots.t
    for k in range(len(t)):
        pin.forwardKinematics(model, data, knots.q[k], knots.v[k])
        pin.updateFramePlacements(model, data)
        for frame in FEET + HANDS:
            active, wrench = knots.active(frame, t[k]), knots.force(frame, k)
            if not active:
                worst["free_force"] = max(worst["free_force"], float(np.abs(wrench).max()))
                continue
            span = active[0]
            normal = np.asarray(span["normal"], dtype=float)
            fn = float(wrench[:3] @ normal)
            ft = float(np.linalg.norm(wrench[:3] - fn * normal))
            worst["friction"] = max(worst["friction"], max(0.0, ft - friction_share * span["mu"] * fn, -fn) / weight)
            lifting = t[k] >= span["t1"] - TIME_TOL and span["t1"] < t[-1] - TIME_TOL   # at t1 the frame lifts off
            if frame in HANDS and fn < hand[0] and not lifting:
                hand = (fn, f"{frame} at t={t[k]:.2f} s")
            c = (_foot(robot, data, soles[frame], wrench, span, frame, cop_share) if frame in FEET
                 else _hand(robot, model, data, frame))
            if frame in FEET and c.normal_force < COP_MIN_FORCE and not lifting:
                unloaded.append((c.normal_force, f"{frame} at t={t[k]:.2f} s ({c.normal_force:.1f} N, {c.moment:.2f} N·m)"))
            for key, value in (("cop", c.cop), ("spin", c.spin), ("sole_height", c.height), ("sole_tilt", c.tilt)):
                worst[key] = max(worst[key], value)
            moved = float(np.linalg.norm(c.point - starts.setdefault((frame, span["t0"]), c.point)))
            if moved > drift:
                drift, where = moved, f"{frame} at t={t[k]:.2f} s"
            if not lifting:
                worst["slip"] = max(worst["slip"], c.speed)
    return ContactFigures(drift=drift, drift_where=where, hand_force=hand[0], hand_force_where=hand[1],
                          unloaded=len(unloaded), unloaded_where=min(unloaded)[1] if unloaded else "", **worst)


class JointFigures(NamedTuple):
    torque_ratio: np.ndarray        # per joint, max |tau| / limit over the knots
    max_torque_ratio: float
    joint_limit_violation: float    # rad beyond a position limit
    velocity_ratio: float           # max |v| / limit


def joint_figures(robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> JointFigures:
    ratio = (np.abs(tau) / np.asarray(robot.torque_limit)).max(axis=0)
    joints = q[:, 7:]
    violation = float(np.max(np.maximum(0.0, np.maximum(robot.position_lower - joints, joints - robot.position_upper))))
    return JointFigures(ratio, float(ratio.max()), violation, float(np.max(np.abs(v[:, 6:]) / np.asarray(robot.velocity_limit))))


def impulse_jumps(knots: PlanKnots) -> list[float]:
    """The largest velocity change (rad/s, m/s) into every landing knot."""
    return [float(np.abs(knots.v[k] - knots.v[k - 1]).max()) for k in sorted(knots.landings()) if k > 0]


class Clearance(NamedTuple):
    distance: float   # m, signed (negative: penetration)
    where: str        # "shape/obstacle at t=... s"


def min_clearance(model: pin.Model, shapes, obstacles, t: np.ndarray, q: np.ndarray) -> Clearance:
    """The smallest signed coal distance between `shapes` (collision_shapes.robot_shapes of the robot
    `model` is) and `obstacles` (collision_shapes.obstacle_shapes) at the knots and between them
    (knots.along). Exact: coal runs on every pair whose bounding sphere touches the obstacle's box
    and on the others in order of that bound while it can beat the best so far."""
    if not shapes or not obstacles:
        return Clearance(float("inf"), "")
    joints = sorted({s.joint for s in shapes})
    column = np.array([joints.index(s.joint) for s in shapes])
    centres, radii = [], []
    for s in shapes:
        s.shape.computeLocalAABB()
        centres.append(s.placement.act(np.asarray(s.shape.aabb_center, dtype=float)))
        radii.append(float(s.shape.aabb_radius))
    centres, radii = np.array(centres), np.array(radii)
    lows, highs = [], []
    for _, obstacle in obstacles:
        obstacle.computeLocalAABB()
        lows.append(np.asarray(obstacle.aabb_local.min_, dtype=float))
        highs.append(np.asarray(obstacle.aabb_local.max_, dtype=float))
    lows, highs = np.array(lows), np.array(highs)
    data, request, result, identity = model.createData(), coal.DistanceRequest(), coal.DistanceResult(), coal.Transform3s()
    best, where = float("inf"), ""
    for time, configuration in along(model, t, q):
        pin.forwardKinematics(model, data, configuration)
        R = np.array([data.oMi[j].rotation for j in joints])[column]
        world = np.einsum("sij,sj->si", R, centres) + np.array([data.oMi[j].translation for j in joints])[column]
        gap = np.linalg.norm(np.maximum(0.0, np.maximum(lows[None] - world[:, None], world[:, None] - highs[None])), axis=2)
        bound = gap - radii[:, None]                                  # shapes × obstacles, a lower bound when > 0
        bound[bound <= 0.0] = -np.inf                                  # touching the box: always exact
        for flat in np.argsort(bound, axis=None):
            i, j = np.unravel_index(flat, bound.shape)
            if bound[i, j] >= best:
                break
            M = data.oMi[shapes[i].joint] * shapes[i].placement
            result.clear()
            d = coal.distance(shapes[i].shape, coal.Transform3s(M.rotation, M.translation), obstacles[j][1], identity, request, result)
            if d < best:
                best, where = float(d), f"{shapes[i].name}/{obstacles[j][0]} at t={time:.3f} s"
    return Clearance(best, where)


def ends_past(robot, scene, model: pin.Model, knots: PlanKnots) -> tuple[bool, bool]:
    """(the base and both feet where the motion must end (planner_core.ends: the scene's end box, or
    beyond every obstacle the torso's path crosses in x), both feet in contact and loaded at the end)."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, knots.q[0])
    x_start = data.oMf[robot.frame_ids["T"]].translation[0]
    pin.framesForwardKinematics(model, data, knots.q[-1])
    x_end = data.oMf[robot.frame_ids["T"]].translation[0]
    feet = {f: data.oMf[robot.frame_ids[f]].translation.copy() for f in FEET}
    past = ends.ends_past(scene, (float(x_start), float(x_end)), knots.q[-1][:3], feet)
    end = knots.t[-1]
    both = all(any(s["frame"] == f and s["t1"] >= end - TIME_TOL for s in knots.spans) and knots.force(f, -1)[2] > 0.0 for f in FEET)
    return past, bool(both)


def contact_targets(kin_plan) -> dict:
    """(segment end time, frame) -> Bézier position of every foot or hand that moves in a segment
    and touches after it (and of feet at the plan's end): where the plan should bring them."""
    times = kin_plan.sequence.times
    segments = kin_plan.sequence.segments
    out = {}
    for j, segment in enumerate(segments):
        for frame in FEET + HANDS:
            touches = j + 1 < len(kin_plan.planned.contacts) and frame in kin_plan.planned.contacts[j + 1]
            if segment.role(frame) == "motion" and (touches or (frame in FEET and j == len(segments) - 1)):
                out[(float(times[j + 1]), frame)] = kin_plan.trajectories[frame].position(times[j + 1])[0]
    return out


class TargetError(NamedTuple):
    time: float       # s
    frame: str
    error: float      # m from the target at the knot nearest `time`


def target_errors(robot, model: pin.Model, knots: PlanKnots, targets: Mapping) -> tuple[TargetError, ...]:
    """Per entry of `targets` ((time, frame) -> world position, as contact_targets), the error."""
    data, out = model.createData(), []
    for (time, frame), point in targets.items():
        k = int(np.argmin(np.abs(knots.t - time)))
        pin.framesForwardKinematics(model, data, knots.q[k])
        out.append(TargetError(float(time), frame, float(np.linalg.norm(data.oMf[robot.frame_ids[frame]].translation - np.asarray(point)))))
    return tuple(out)
