"""Independent checks of a dynamic plan (the Plan JSON "dynamic" block).

Nothing here uses the solver's models or residuals: dynamics are re-derived with Pinocchio's RNEA and
joint Jacobians; friction, centre of pressure, slip, drift, sole pose, clearance, ends and targets are
planner_core.motion_metrics' figures of the plan's knots (the same functions give the dynamic report
its figures); clearance, contact depth and the hands' contact patches are planner_core.verify_contacts'
(coal on the robot's collision geometry and, independently, on its visual meshes' hulls). Only the physical model is
shared: the robot's Pinocchio model with the armature (rotor inertia) the plan says it used.

    report = verify_dynamic(plan, robot, scene)          # plan: DynamicPlan or its JSON dict
    report.passed, report.check("rnea_torque").value

Knot convention (planner_core.dynamic.result): tau[k] acts from knot k to k+1 with symplectic Euler,
v[k+1] = v[k] + a[k] dt, q[k+1] = q[k] ⊕ v[k+1] dt; where a contact is made at knot k+1 the step
k → k+1 also contains the impact, so that interval is left out of the torque check and its velocity
change is reported as an impulse instead.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np
import pinocchio as pin

from . import motion_metrics as metrics
from .checks import Check, Report
from .verify_contacts import CLEARANCE_MARGIN, contact_checks
from .motion_metrics import contact_targets
from .frames import FEET, HANDS
from .robot.soles import sole_joint

__all__ = ["verify_dynamic", "dynamics_residuals", "contact_targets", "Dynamics"]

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


class Dynamics(NamedTuple):
    rnea: float           # N·m: max |RNEA(q, v, a) - J^T f - tau| over actuated joints
    base: float           # N, N·m: max free-flyer residual
    integration: float    # rad/s, m/s: max |(q[k+1] ⊖ q[k]) / dt - v[k+1]|


def dynamics_residuals(knots: metrics.PlanKnots, robot, model: pin.Model) -> Dynamics:
    """RNEA with the contact wrenches on every step but those into a landing (see the module docstring)."""
    data = model.createData()
    t, q, v = knots.t, knots.q, knots.v
    # the wrench acts on the body that touches (a foot: the last joint below its frame), about the planned frame
    joints = {f: model.frames[robot.contact_frame_id(f)].parentJoint for f in FEET + HANDS}   # a hand: at its patch
    joints.update({f: sole_joint(model, joints[f]) for f in FEET})
    landings = knots.landings()
    rnea, base, integration = 0.0, 0.0, 0.0
    for k in range(len(t) - 1):
        if k + 1 in landings:
            continue
        dt = t[k + 1] - t[k]
        integration = max(integration, float(np.abs(pin.difference(model, q[k], q[k + 1]) / dt - v[k + 1]).max()))
        generalized = pin.rnea(model, data, q[k], v[k], (v[k + 1] - v[k]) / dt).copy()
        pin.computeJointJacobians(model, data, q[k])
        pin.updateFramePlacements(model, data)
        for f in FEET + HANDS:
            if not knots.active(f, t[k]):
                continue
            J = pin.getJointJacobian(model, data, joints[f], pin.LOCAL_WORLD_ALIGNED)
            w = np.zeros(6)
            w[: len(knots.forces[f][k])] = knots.forces[f][k]
            w[3:] += np.cross(data.oMf[robot.contact_frame_id(f)].translation - data.oMi[joints[f]].translation, w[:3])
            generalized -= J.T @ w
        base = max(base, float(np.abs(generalized[:6]).max()))
        rnea = max(rnea, float(np.abs(generalized[6:] - knots.tau[k]).max()))
    return Dynamics(rnea, base, integration)


def verify_dynamic(plan, robot, scene, target_tolerance: float = TOL_TARGET,
                   targets: Mapping | None = None, clearance_margin: float = CLEARANCE_MARGIN) -> Report:
    """Run every check (see the module docstring). `targets` (optional) maps (segment end time, frame)
    to a world position that the frame must reach within `target_tolerance`; every link not in contact
    keeps `clearance_margin` (m) from the obstacles (planner_core.verify_contacts)."""
    knots = metrics.PlanKnots.of(plan)
    model = metrics.physical_model(robot, knots.armature)
    d = dynamics_residuals(knots, robot, model)
    j = metrics.joint_figures(robot, knots.q, knots.v, knots.tau)
    c = metrics.contact_figures(knots, robot, model, FRICTION_SHARE, COP_SHARE)
    past, both = metrics.ends_past(robot, scene, model, knots)
    checks = [
        Check("rnea_torque", d.rnea <= TOL_RNEA, d.rnea, TOL_RNEA, "max |RNEA(q,v,a) - J^T f - tau| over actuated joints (N·m)"),
        Check("rnea_base", d.base <= TOL_RNEA, d.base, TOL_RNEA, "max free-flyer residual (N, N·m): no force on the base but contacts"),
        Check("integration", d.integration <= TOL_INTEGRATION, d.integration, TOL_INTEGRATION, "max |(q[k+1] ⊖ q[k])/dt - v[k+1]|"),
        Check("torque_limits", j.max_torque_ratio <= TORQUE_SHARE + TOL_TORQUE_RATIO, j.max_torque_ratio,
              TORQUE_SHARE + TOL_TORQUE_RATIO, "max |tau| / limit, every joint (held ones with their holding torques)"),
        Check("joint_limits", j.joint_limit_violation <= TOL_JOINT_LIMIT, j.joint_limit_violation, TOL_JOINT_LIMIT,
              "rad beyond a position limit"),
        Check("friction", c.friction <= TOL_FRICTION, c.friction, TOL_FRICTION,
              f"max(|f_t| - {FRICTION_SHARE:g} mu f_n, -f_n) / (m g), circular cone"),
        Check("centre_of_pressure", c.cop <= TOL_COP, c.cop, TOL_COP, f"m outside {COP_SHARE:g} of the sole rectangle's half extents, "
              f"soles carrying >= {metrics.COP_MIN_FORCE:g} N (below it the CoP is undefined: unloaded_soles)"),
        Check("unloaded_soles", True, float(c.unloaded), float("nan"),
              f"knots where a sole in contact (not at its lift-off) carries < {metrics.COP_MIN_FORCE:g} N, "
              f"least loaded {c.unloaded_where or 'none'}", information=True),
        Check("hand_normal_force", c.hand_force >= HAND_MIN_FORCE, c.hand_force, HAND_MIN_FORCE,
              f"least normal force (N) of a holding hand, {c.hand_force_where or 'none'}"),
        Check("no_slip", c.slip <= TOL_SLIP, c.slip, TOL_SLIP,
              "max speed (m/s) of a contact point (sole centre, hand frame) over [t0, t1) of its contacts"),
        Check("contact_drift", c.drift <= TOL_DRIFT, c.drift, TOL_DRIFT,
              f"max distance (m) a contact point (sole centre, hand frame) moved from where its contact began, {c.drift_where or 'none'}"),
        Check("sole_height", c.sole_height <= TOL_SOLE_HEIGHT, c.sole_height, TOL_SOLE_HEIGHT,
              "max |distance| (m) of a sole centre in contact from its surface plane"),
        Check("sole_tilt", c.sole_tilt <= TOL_SOLE_TILT, c.sole_tilt, TOL_SOLE_TILT, "max angle (rad) between a sole in contact and its surface"),
        Check("foot_rotation_in_contact", c.spin <= TOL_SPIN, c.spin, TOL_SPIN, "max sole angular speed in contact (rad/s)"),
        Check("no_force_off_contact", c.free_force <= TOL_FREE_FORCE, c.free_force, TOL_FREE_FORCE, "N on frames not in contact"),
        *contact_checks(robot, scene, model, knots.t, knots.q, knots.spans, knots.forces, clearance_margin),
        Check("impulse_velocity_jump", True, max(metrics.impulse_jumps(knots), default=0.0), float("nan"),
              "largest velocity change at a landing (rad/s)", information=True),
        Check("ends_past_obstacles", past, float(past), 1.0, "base and both soles beyond the obstacles crossed"),
        Check("ends_on_both_feet", both, float(both), 1.0, "both feet in contact and loaded at the end"),
    ]
    if targets:
        errors = metrics.target_errors(robot, model, knots, targets)
        worst = max(errors, key=lambda e: e.error)
        checks.append(Check("contact_targets", worst.error <= target_tolerance, worst.error, target_tolerance,
                            f"m from the Bézier target at the segment end, worst {worst.frame} at t={worst.time:.2f} s"))
    return Report(tuple(checks))
