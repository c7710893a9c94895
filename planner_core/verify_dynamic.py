"""Independent checks of a dynamic plan (the Plan JSON "dynamic" block).

Nothing here uses the solver's models or residuals: dynamics are re-derived with Pinocchio's RNEA and
frame Jacobians, friction and centre of pressure from the reported wrenches with the true (circular)
cone and the robot profile's sole rectangle, slip from frame velocities, drift and sole pose (height
and tilt against the surface) from placements, clearance, contact depth and the hands' contact
patches with coal (planner_core.verify_contacts: the robot's collision geometry and, independently, its
visual meshes' hulls), at the knots and every knots.SAMPLE_SPACING_S between them. Only the
physical model is shared: the robot's Pinocchio model with the armature (rotor inertia) the plan says
it used.

    report = verify_dynamic(plan, robot, scene)          # plan: DynamicPlan or its JSON dict
    report.passed, report.check("rnea_torque").value

Knot convention (planner_core.dynamic.result): tau[k] acts from knot k to k+1 with symplectic Euler,
v[k+1] = v[k] + a[k] dt, q[k+1] = q[k] ⊕ v[k+1] dt; where a contact is made at knot k+1 the step
k → k+1 also contains the impact, so that interval is left out of the torque check and its velocity
change is reported as an impulse instead.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import pinocchio as pin

from .checks import Check, Report
from .verify_contacts import CLEARANCE_MARGIN, contact_checks

GRAVITY = 9.81
FEET = ("LF", "RF")
HANDS = ("LH", "RH")

#: Tolerances (named so that the report states them).
TOL_RNEA = 1e-3              # N·m (actuated) and N / N·m (free-flyer rows)
TOL_INTEGRATION = 1e-6       # rad/s or m/s
TOL_TORQUE_RATIO = 1e-6       # beyond TORQUE_SHARE
TOL_JOINT_LIMIT = 1e-3       # rad
TOL_FRICTION = 1e-3          # × body weight
TOL_COP = 1e-3               # m outside the sole rectangle
TOL_SLIP = 0.01              # m/s
TOL_SPIN = 0.1               # rad/s of a sole in contact: its toe, 10 cm out, then moves 1 cm/s (TOL_SLIP)
TOL_FREE_FORCE = 1e-9        # N: wrench rows of a frame not in contact
TOL_TARGET = 0.03            # m
TOL_DRIFT = 0.01             # m a contact point may move from where its contact began
TOL_SOLE_HEIGHT = 0.002      # m between a sole centre in contact and its surface plane
#: Margins every plan keeps (issue 19): the share of μ the tangential force may use, of the sole's half
#: extents the centre of pressure may reach, of each torque limit |tau| may reach; the least normal
#: force (N) of a holding hand.
FRICTION_SHARE = 0.8
COP_SHARE = 0.8
TORQUE_SHARE = 0.9
HAND_MIN_FORCE = 5.0
TOL_SOLE_TILT = 0.05         # rad between a sole in contact and its surface (about 3 deg)


def contact_targets(kin_plan) -> dict:
    """(segment end time, frame) -> Bézier position of every foot or hand that moves in a segment
    and touches after it (and of feet at the plan's end): where verify_dynamic expects them."""
    times = kin_plan.sequence.times
    segments = kin_plan.sequence.segments
    out = {}
    for j, segment in enumerate(segments):
        for frame in FEET + HANDS:
            touches = j + 1 < len(kin_plan.planned.contacts) and frame in kin_plan.planned.contacts[j + 1]
            if segment.role(frame) == "motion" and (touches or (frame in FEET and j == len(segments) - 1)):
                out[(float(times[j + 1]), frame)] = kin_plan.trajectories[frame].position(times[j + 1])[0]
    return out


def _as_arrays(plan) -> dict:
    if hasattr(plan, "to_json_dict"):
        plan = plan.to_json_dict()
    return {
        "t": np.asarray(plan["t"], dtype=float), "q": np.asarray(plan["q"], dtype=float),
        "v": np.asarray(plan["v"], dtype=float), "tau": np.asarray(plan["tau"], dtype=float),
        "contacts": list(plan["contacts"]),
        "forces": {f: np.asarray(w, dtype=float) for f, w in plan["forces"].items()},
        "armature": np.asarray(plan.get("armature", []), dtype=float),
        "report": plan.get("report", {}),
    }


def _physical_model(robot, armature: np.ndarray) -> pin.Model:
    model = pin.Model(robot.model)
    if armature.size:
        values = model.armature.copy()
        values[6:] = armature
        model.armature = values
    return model


def _last_joint(model: pin.Model, joint: int) -> int:
    while len(model.children[joint]) == 1:
        joint = model.children[joint][0]
    return joint


def verify_dynamic(plan, robot, scene, target_tolerance: float = TOL_TARGET,
                   targets: Mapping | None = None, clearance_margin: float = CLEARANCE_MARGIN) -> Report:
    """Run every check (see the module docstring). `targets` (optional) maps (segment end time, frame)
    to a world position that the frame must reach within `target_tolerance`; every link not in contact
    keeps `clearance_margin` (m) from the obstacles."""
    p = _as_arrays(plan)
    t, q, v, tau, forces = p["t"], p["q"], p["v"], p["tau"], p["forces"]
    model = _physical_model(robot, p["armature"])
    data = model.createData()
    K, nv = len(t), model.nv
    weight = robot.mass * GRAVITY
    spans = p["contacts"]

    def in_contact(frame, time):
        return [s for s in spans if s["frame"] == frame and s["t0"] - 1e-9 <= time <= s["t1"] + 1e-9]

    contact_joint = {f: (_last_joint(model, model.frames[robot.frame_ids[f]].parentJoint) if f in FEET
                         else model.frames[robot.frame_ids[f]].parentJoint) for f in FEET + HANDS}
    landing = {k for k in range(K) for s in spans if s["t0"] > t[0] + 1e-9 and abs(t[k] - s["t0"]) < 1e-9}

    # Kinematics per knot: frame placements, Jacobians, velocities.
    fids = {f: robot.contact_frame_id(f) for f in FEET + HANDS}   # a hand's force acts at its contact patch
    rnea_worst, base_worst, integ_worst, jumps = 0.0, 0.0, 0.0, [0.0]
    slip, spin, friction, cop, free_force = 0.0, 0.0, 0.0, 0.0, 0.0
    hand_force = (np.inf, "none")      # least normal force (N) of a holding hand, and where
    drift, sole_height, sole_tilt = (0.0, ""), 0.0, 0.0
    contact_start = {}     # (frame, span t0) -> contact point at the span's first knot (world m)
    # The sole frame (centre of the sole, axes of the standing foot) on the body that touches: the foot
    # frame may sit above an ankle joint (G1's is on the pitch link, above the roll joint).
    soles = {}
    q0_data = model.createData()
    pin.framesForwardKinematics(model, q0_data, robot.q0)
    for foot in FEET:
        sole0 = pin.SE3(np.eye(3), q0_data.oMf[fids[foot]].translation + np.asarray(robot.sole_offset[foot]))
        soles[foot] = q0_data.oMi[contact_joint[foot]].actInv(sole0)     # sole frame in the body's joint frame
    for k in range(K):
        pin.computeJointJacobians(model, data, q[k])
        pin.forwardKinematics(model, data, q[k], v[k])
        pin.updateFramePlacements(model, data)
        for f in FEET + HANDS:
            active = in_contact(f, t[k])
            w = forces.get(f, np.zeros((K, 6 if f in FEET else 3)))[k]
            if not active:
                free_force = max(free_force, float(np.abs(w).max()))
                continue
            span = active[0]
            normal = np.asarray(span["normal"], dtype=float)
            fn = float(w[:3] @ normal)
            ft = float(np.linalg.norm(w[:3] - fn * normal))
            friction = max(friction, max(0.0, ft - FRICTION_SHARE * span["mu"] * fn, -fn) / weight)
            if f in HANDS:
                hand_force = min(hand_force, (fn, f"{f} at t={t[k]:.2f} s"))
            oMf = data.oMf[fids[f]]
            if f in FEET:
                oMs = data.oMi[contact_joint[f]] * soles[f]
                sole_point, R = oMs.translation, oMs.rotation
                moment = w[3:] - np.cross(sole_point - oMf.translation, w[:3])
                f_local, m_local = R.T @ w[:3], R.T @ moment
                if f_local[2] > 1e-6:
                    cop_xy = np.array([-m_local[1], m_local[0]]) / f_local[2]
                    cop = max(cop, float(np.linalg.norm(np.maximum(0.0, np.abs(cop_xy) - COP_SHARE * robot.sole_half_extents[f]))))
                # velocity of the sole body (last joint below the foot frame) at the sole centre
                joint = contact_joint[f]
                oMi = data.oMi[joint]
                local = data.v[joint]
                angular = oMi.rotation @ local.angular
                point_velocity = oMi.rotation @ local.linear + np.cross(angular, sole_point - oMi.translation)
                velocity = pin.Motion(point_velocity, angular)
                speed = float(np.linalg.norm(point_velocity))
                spin = max(spin, float(np.linalg.norm(angular)))
                point = np.asarray(span["point"], dtype=float)
                sole_height = max(sole_height, abs(float((sole_point - point) @ normal)))
                sole_tilt = max(sole_tilt, float(np.arccos(np.clip(R[:, 2] @ normal, -1.0, 1.0))))
                contact_point = sole_point
            else:
                speed = float(np.linalg.norm(pin.getFrameVelocity(model, data, fids[f], pin.LOCAL_WORLD_ALIGNED).linear))
                contact_point = oMf.translation.copy()
            start = contact_start.setdefault((f, span["t0"]), contact_point)
            moved = float(np.linalg.norm(contact_point - start))
            if moved > drift[0]:
                drift = (moved, f"{f} at t={t[k]:.2f} s")
            if t[k] < span["t1"] - 1e-9 or span["t1"] >= t[-1] - 1e-9:   # at t1 the frame lifts off
                slip = max(slip, speed)
        if k + 1 < K:
            dt = t[k + 1] - t[k]
            if k + 1 in landing:
                jumps.append(float(np.abs(v[k + 1] - v[k]).max()))
                continue
            integ_worst = max(integ_worst, float(np.abs(pin.difference(model, q[k], q[k + 1]) / dt - v[k + 1]).max()))
            a = (v[k + 1] - v[k]) / dt
            generalized = pin.rnea(model, data, q[k], v[k], a).copy()
            pin.computeJointJacobians(model, data, q[k])
            pin.updateFramePlacements(model, data)
            for f in FEET + HANDS:
                if not in_contact(f, t[k]):
                    continue
                # The wrench acts on the body that touches (for a foot: the last joint below the foot
                # frame), about the planned frame's origin: move it to that joint's origin.
                joint = contact_joint[f]
                J = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)
                w = np.zeros(6)
                w[: len(forces[f][k])] = forces[f][k]
                lever = data.oMf[fids[f]].translation - data.oMi[joint].translation
                w[3:] += np.cross(lever, w[:3])
                generalized -= J.T @ w
            base_worst = max(base_worst, float(np.abs(generalized[:6]).max()))
            rnea_worst = max(rnea_worst, float(np.abs(generalized[6:] - tau[k]).max()))
    ratio = float(np.max(np.abs(tau) / np.asarray(robot.torque_limit)))
    joints = q[:, 7:]
    joint_violation = float(np.max(np.maximum(0.0, np.maximum(robot.position_lower - joints, joints - robot.position_upper))))
    past, both = _ends_past(robot, scene, model, q, forces, spans, t)
    checks = [
        Check("rnea_torque", rnea_worst <= TOL_RNEA, rnea_worst, TOL_RNEA, "max |RNEA(q,v,a) - J^T f - tau| over actuated joints (N·m)"),
        Check("rnea_base", base_worst <= TOL_RNEA, base_worst, TOL_RNEA, "max free-flyer residual (N, N·m): no force on the base but contacts"),
        Check("integration", integ_worst <= TOL_INTEGRATION, integ_worst, TOL_INTEGRATION, "max |(q[k+1] ⊖ q[k])/dt - v[k+1]|"),
        Check("torque_limits", ratio <= TORQUE_SHARE + TOL_TORQUE_RATIO, ratio, TORQUE_SHARE + TOL_TORQUE_RATIO,
              "max |tau| / limit, every joint (held ones with their holding torques)"),
        Check("joint_limits", joint_violation <= TOL_JOINT_LIMIT, joint_violation, TOL_JOINT_LIMIT, "rad beyond a position limit"),
        Check("friction", friction <= TOL_FRICTION, friction, TOL_FRICTION,
              f"max(|f_t| - {FRICTION_SHARE:g} mu f_n, -f_n) / (m g), circular cone"),
        Check("centre_of_pressure", cop <= TOL_COP, cop, TOL_COP, f"m outside {COP_SHARE:g} of the sole rectangle's half extents"),
        Check("hand_normal_force", hand_force[0] >= HAND_MIN_FORCE, float(hand_force[0]), HAND_MIN_FORCE,
              f"least normal force (N) of a holding hand, {hand_force[1]}"),
        Check("no_slip", slip <= TOL_SLIP, slip, TOL_SLIP, "max speed (m/s) of a contact point (sole centre, hand frame) over [t0, t1) of its contacts"),
        Check("contact_drift", drift[0] <= TOL_DRIFT, drift[0], TOL_DRIFT,
              f"max distance (m) a contact point (sole centre, hand frame) moved from where its contact began, {drift[1] or 'none'}"),
        Check("sole_height", sole_height <= TOL_SOLE_HEIGHT, sole_height, TOL_SOLE_HEIGHT, "max |distance| (m) of a sole centre in contact from its surface plane"),
        Check("sole_tilt", sole_tilt <= TOL_SOLE_TILT, sole_tilt, TOL_SOLE_TILT, "max angle (rad) between a sole in contact and its surface"),
        Check("foot_rotation_in_contact", spin <= TOL_SPIN, spin, TOL_SPIN, "max sole angular speed in contact (rad/s)"),
        Check("no_force_off_contact", free_force <= TOL_FREE_FORCE, free_force, TOL_FREE_FORCE, "N on frames not in contact"),
        *contact_checks(robot, scene, model, t, q, spans, forces, clearance_margin),
        Check("impulse_velocity_jump", True, max(jumps), float("nan"), "largest velocity change at a landing (rad/s)",
              information=True),
        Check("ends_past_obstacles", past, float(past), 1.0, "base and both soles beyond the obstacles crossed"),
        Check("ends_on_both_feet", both, float(both), 1.0, "both feet in contact and loaded at the end"),
    ]
    if targets:
        worst, where = 0.0, ""
        for (time, frame), point in targets.items():
            k = int(np.argmin(np.abs(t - time)))
            pin.framesForwardKinematics(model, data, q[k])
            error = float(np.linalg.norm(data.oMf[robot.frame_ids[frame]].translation - np.asarray(point)))
            if error >= worst:
                worst, where = error, f"{frame} at t={time:.2f} s"
        checks.append(Check("contact_targets", worst <= target_tolerance, worst, target_tolerance,
                            f"m from the Bézier target at the segment end, worst {where}"))
    return Report(tuple(checks))


def _ends_past(robot, scene, model, q, forces, spans, t) -> tuple[bool, bool]:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q[0])
    x_start = data.oMf[robot.frame_ids["T"]].translation[0]
    pin.framesForwardKinematics(model, data, q[-1])
    x_end = data.oMf[robot.frame_ids["T"]].translation[0]
    crossed = [o for o in scene.obstacles if min(x_start, x_end) < o.vertices[:, 0].max() and o.vertices[:, 0].min() < max(x_start, x_end)]
    beyond = max((o.vertices[:, 0].max() for o in crossed), default=-np.inf)
    soles_x = [data.oMf[robot.frame_ids[f]].translation[0] for f in FEET]
    past = bool(q[-1][0] > beyond and all(x > beyond for x in soles_x))
    both = all(any(s["frame"] == f and s["t1"] >= t[-1] - 1e-9 for s in spans) and forces[f][-1][2] > 0.0 for f in FEET)
    return past, bool(both)
