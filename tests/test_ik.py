"""Inverse kinematics of the kinematic guide: the pose reaches the planned frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner_core.ik import FrameFollower, guide_configuration
from planner_core.kinematic import plan_kinematic
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence

SEQUENCE = Path(__file__).resolve().parents[1] / "environments" / "sequences" / "g1_knee_knocker.seq.toml"


def test_guide_pose_reaches_the_planned_frames():
    scene, robot = load_scene("knee_knocker"), load_robot("g1")
    plan = plan_kinematic(scene, robot, load_sequence(SEQUENCE, scene, robot))
    follower = FrameFollower(robot)
    q = robot.standing_configuration(scene.start)
    start = robot.frame_positions(guide_configuration(follower, plan, 0.0, q))
    for frame, position in start.items():  # at t = 0 the references are the standing pose
        assert np.linalg.norm(position - plan.planned.start[frame]) < 2e-3, frame
    for t in np.linspace(0.0, 4.5, 31):  # left hand reaches the jamb, the left foot lifts
        q = guide_configuration(follower, plan, float(t), q)
    reached = robot.frame_positions(q)
    for frame in ("RF", "LH", "T"):  # stance foot, hand on its hold, torso
        assert np.linalg.norm(reached[frame] - plan.trajectories[frame].position([4.5])[0]) < 0.03, frame
    assert np.all(q[7:] >= robot.position_lower - 1e-9) and np.all(q[7:] <= robot.position_upper + 1e-9)


def reference_step_loop(follower, q, references, contacts, bounds, iterations):
    """The Gauss-Newton steps of planner_core.ik written out in NumPy (stacked rows, LU solve): an
    independent computation for the compiled kernel."""
    from planner_core.ik import CONTACT_GAIN, FRAME_WEIGHTS, IK_DAMPING, IK_MAX_STEP, IK_POSTURE
    from planner_core.frames import FRAMES
    import pinocchio as pin

    model, data, robot = follower.model, follower.model.createData(), follower.robot
    lower, upper = bounds
    q = np.array(q, dtype=float)
    for _ in range(iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        rows, errors = [], []
        for frame in FRAMES:
            fid = robot.frame_ids[frame]
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            w = FRAME_WEIGHTS[frame] * (CONTACT_GAIN if frame in contacts else 1.0)
            rows.append(w * J[:3])
            errors.append(w * (np.asarray(references[frame]) - data.oMf[fid].translation))
            if frame in follower.rotations:
                R = data.oMf[fid].rotation
                rows.append(w * J[3:])
                errors.append(w * (R @ pin.log3(R.T @ follower.rotations[frame])))
        rows.append(IK_POSTURE * np.eye(model.nv))
        errors.append(IK_POSTURE * pin.difference(model, q, follower.q_standing))
        A, e = np.vstack(rows), np.concatenate(errors)
        dq = np.linalg.solve(A.T @ A + IK_DAMPING * np.eye(model.nv), A.T @ e)
        if np.linalg.norm(dq) > IK_MAX_STEP:
            dq *= IK_MAX_STEP / np.linalg.norm(dq)
        q = pin.integrate(model, q, dq)
        q[7:] = np.clip(q[7:], lower, upper)
        if np.linalg.norm(dq) < 1e-6:
            break
    return q


def test_compiled_steps_match_a_numpy_reference():
    """follow() over 40 knots of the G1 crossing, with speed bounds, against the NumPy steps knot by
    knot from the same warm start (agreement to 1e-9 rad: rounding only)."""
    from planner_core.frames import FRAMES

    scene, robot = load_scene("knee_knocker"), load_robot("g1")
    plan = plan_kinematic(scene, robot, load_sequence(SEQUENCE, scene, robot))
    follower = FrameFollower(robot)
    times = np.linspace(3.0, 5.0, 40)   # the left hand on the jamb, the left foot lifting
    references = {f: plan.trajectories[f].position(times) for f in FRAMES}
    segments = np.searchsorted(plan.sequence.times, times, side="right") - 1
    contacts = [plan.planned.contacts[j] for j in segments]
    q_start = guide_configuration(follower, plan, 3.0, robot.standing_configuration(scene.start))
    speed = np.full((len(times), robot.model.nv - 6), 0.02)   # rad per knot: binds on some joints
    q = follower.follow(q_start, references, contacts, max_change=speed)
    previous = q_start
    for k in range(len(times)):
        near = (np.maximum(robot.position_lower, previous[7:] - speed[k]), np.minimum(robot.position_upper, previous[7:] + speed[k]))
        expected = reference_step_loop(follower, previous, {f: references[f][k] for f in FRAMES}, contacts[k], near, 15)
        np.testing.assert_allclose(q[k], expected, atol=1e-9, err_msg=f"knot {k}")
        previous = q[k]
    assert np.any(np.isclose(np.abs(np.diff(q[:, 7:], axis=0)), 0.02, atol=1e-12))   # the speed bound acted
