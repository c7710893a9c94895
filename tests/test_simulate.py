"""MuJoCo rollouts (planner_core.simulate): the model against Pinocchio, a short G1 step solved by the
dynamic stage and simulated under the whole-body controller (it must stay upright), the record's
bit-exact replay from model.xml, and the CLI's errors. The knee-knocker crossings are in
bench/simulate.py. Budget: about 60 s on the 2-core machine."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from planner_core.dynamic import DynamicOptions, plan_dynamic
from planner_core.errors import SpecError
from planner_core.dynamic.synthetic import step_sequence_toml, synthetic_plan
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.simulate import read_rollout, replay, simulate, summarise, write_rollout
from planner_core.simulate import SimulateOptions
from planner_core.simulate.controller import ActiveContact, WholeBodyController
from planner_core.simulate.kinematics import contact_joint, control_model
from planner_core.simulate.model import build_model
from planner_core.simulate.reference import Sample
from planner_core.simulate.shapes import simulation_shapes, sole_boxes
from planner_core.simulate.state import layout, to_mujoco, to_pinocchio
from workbench.cli import main

ARMATURE = 0.05


def pinocchio_with_armature(robot) -> pin.Model:
    model = pin.Model(robot.model)
    values = model.armature.copy()
    values[6:] = ARMATURE
    model.armature = values
    return model


@pytest.mark.parametrize("name", ["g1", "valkyrie", "ergocub"])
def test_model_matches_pinocchio(name, robots):
    """Frame positions at random configurations (1e-9 m), total mass (1e-9 kg) and forward dynamics
    without contacts (1e-7 of the accelerations' scale) agree with Pinocchio."""
    robot, scene = robots(name), load_scene("knee_knocker")
    sim = build_model(robot, scene, np.full(robot.model.nv - 6, ARMATURE), lambda surface: 0.6, 0.6)
    model = sim.compile()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    data, where = mujoco.MjData(model), layout(model, sim.joint_names)
    reference = pinocchio_with_armature(robot)
    ref_data = reference.createData()
    assert abs(model.body_mass.sum() - robot.mass) < 1e-9
    rng = np.random.default_rng(3)
    for q in robot.random_configurations(4, rng):
        quaternion = rng.normal(size=4)
        q[:3], q[3:7] = rng.normal(size=3), quaternion / np.linalg.norm(quaternion)
        v = rng.normal(size=reference.nv)
        tau = rng.uniform(-0.5, 0.5, size=reference.nv - 6) * robot.torque_limit
        data.qpos[:], data.qvel[:] = to_mujoco(q, v, where, model.nq, model.nv)
        data.ctrl[where.actuator] = tau
        mujoco.mj_forward(model, data)
        back_q, back_v = to_pinocchio(data.qpos, data.qvel, where)
        assert np.allclose(back_q, q, atol=1e-12) and np.allclose(back_v, v, atol=1e-12)
        pin.framesForwardKinematics(reference, ref_data, q)
        for frame, frame_id in robot.frame_ids.items():
            site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, frame)
            assert np.abs(data.site_xpos[site] - ref_data.oMf[frame_id].translation).max() < 1e-9, frame
        a = pin.aba(reference, ref_data, q, v, np.r_[np.zeros(6), tau])
        rotation = pin.Quaternion(q[3:7]).toRotationMatrix()
        expected = np.r_[rotation @ (a[:3] + np.cross(v[3:6], v[:3])), a[3:6]]   # MuJoCo: world linear acceleration
        scale = np.abs(a).max()
        assert np.abs(data.qacc[:6] - expected).max() < 1e-7 * scale
        assert np.abs(data.qacc[where.dof] - a[6:]).max() < 1e-7 * scale


#: G1's wrist joints, held still by the step's solve (no hand touches anything).
WRISTS = tuple(f"{side}_wrist_{axis}_joint" for side in ("left", "right") for axis in ("roll", "pitch", "yaw"))


@pytest.fixture(scope="module")
def stepped(tmp_path_factory):
    """A 3.2 s G1 step (shift weight, lift the left foot, step back 0.1 m, bring the right one
    alongside) solved by the dynamic stage, then rolled out in MuJoCo and written to disk."""
    robot, scene = load_robot("g1"), load_scene("knee_knocker")
    folder = tmp_path_factory.mktemp("sim")
    path = folder / "step.seq.toml"
    path.write_text(step_sequence_toml(robot, scene, step=-0.10, durations=(0.6, 0.7, 0.6, 0.7, 0.6)))
    options = DynamicOptions().updated({"discretisation.dt": 0.05, "solver.max_iterations": 120, "solver.time_limit_s": 40.0,
                                        "model.locked_joints": WRISTS})   # no hand contact: the wrists held
    plan = plan_dynamic(synthetic_plan(path, scene, robot), robot, scene, options)
    assert plan.report.converged
    rollout = simulate(plan, robot, scene)
    summary = summarise(rollout, plan, robot, scene)
    write_rollout(folder / "out", rollout, summary)
    return plan, rollout, summary, folder / "out"


def test_short_rollout_stays_upright(stepped):
    plan, rollout, summary, _ = stepped
    assert rollout.status == "finished" and summary.fell is None
    assert summary.end_tilt < 0.1 and summary.end_drop < 0.03
    assert summary.max_slip_m < 0.02 and summary.max_penetration_m < 0.01
    assert summary.tracking_max_m["LF"] < 0.03 and summary.tracking_max_m["T"] < 0.03
    assert summary.qp_failures <= 2   # of ~1900 ticks: one stops at proxsuite's iteration limit with this geometry (its torques are kept)
    assert any(event.startswith("LF on ground") for event in summary.events)   # the lifted foot landed
    assert abs(rollout.time[-1] - plan.duration) < 2 * rollout.timestep


def test_workbench_series_are_the_rollouts_tracking_and_forces(stepped, robots):
    """The workbench's plots of a simulation (workbench.simulate_job.trace_series, at the ghost's 50 Hz):
    tracking errors no larger than the summary's maxima, and while both soles stand the measured
    forces carry the robot's weight."""
    from workbench.simulate_job import GHOST_RATE_HZ, trace_series

    plan, rollout, summary, _ = stepped
    times = np.arange(0.0, rollout.time[-1], 1.0 / GHOST_RATE_HZ)
    series = trace_series(rollout.trace, times)
    assert set(series["tracking"]) == set(summary.tracking_max_m) and {"LF", "RF"} <= set(series["force"])
    for frame, error in series["tracking"].items():
        assert np.all(np.isfinite(error)) and np.max(error) <= summary.tracking_max_m[frame] + 1e-9, frame
    weight = pin.computeTotalMass(robots("g1").model) * 9.81
    standing = (times > 0.2) & (times < 0.5)     # the first segment: weight shifting on both soles
    feet = series["force"]["LF"][standing] + series["force"]["RF"][standing]
    assert np.all(np.abs(feet - weight) < 0.15 * weight), (feet.min(), feet.max(), weight)
    planned = series["planned_force"]["LF"][standing] + series["planned_force"]["RF"][standing]
    assert np.all(np.abs(planned - weight) < 0.15 * weight)


def test_record_replays_exactly_from_model_xml(stepped):
    """From mj_resetData of the written model.xml, qpos[0], qvel[0] and ctrl[k] one mj_step at a
    time reproduce every recorded state (MuJoCo is deterministic on one machine)."""
    _, rollout, summary, out = stepped
    model, record = read_rollout(out)
    assert record["ctrl"].shape == (len(record["qpos"]) - 1, model.nu)
    assert float(record["timestep"]) == model.opt.timestep
    result = replay(model, record)
    assert result.steps == len(rollout.ctrl)
    assert result.max_qpos_error == 0.0 and result.max_qvel_error == 0.0
    written = json.loads((out / "summary.json").read_text())
    assert written["crossed"] == summary.crossed and written["max_slip_m"] == summary.max_slip_m


def test_replay_detects_a_changed_control(stepped):
    _, _, _, out = stepped
    model, record = read_rollout(out)
    record = dict(record)
    record["ctrl"] = record["ctrl"].copy()
    record["ctrl"][len(record["ctrl"]) // 2, 0] += 1.0
    assert replay(model, record).max_qpos_error > 1e-9


def test_cli_simulate_needs_a_dynamic_plan(tmp_path, capsys):
    plan = tmp_path / "kinematic.plan.json"
    assert main(["plan", "environments/sequences/g1_knee_knocker.seq.toml", "--out", str(plan)]) == 0
    assert main(["simulate", str(plan), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "kinematic.plan.json" in error and "dynamic" in error


def test_touchdown_ramp_caps_the_new_contact_normal_force(robots):
    """A contact at load share s carries at most s × the robot's weight along its normal (the QP's
    touchdown ramp): standing evenly, the capped sole carries its cap (0.2 of the weight) and not
    half; uncapped, the two soles carry the weight."""
    robot = robots("g1")
    control = control_model(robot, np.full(robot.model.nv - 6, ARMATURE), 1.0)
    controller = WholeBodyController(control, robot.torque_limit, SimulateOptions())
    nv = robot.model.nv
    sample = Sample(0.0, robot.q0, np.zeros(nv), np.zeros(nv), np.zeros(nv - 6),
                    {f: np.zeros(6) for f in ("LF", "RF", "LH", "RH")})
    up = np.array([0.0, 0.0, 1.0])
    weight = controller.weight
    for share, expected in ((1.0, None), (0.2, 0.2 * weight)):
        contacts = [ActiveContact("LF", up, 0.6), ActiveContact("RF", up, 0.6, load=share)]
        command = controller.command(robot.q0, np.zeros(nv), sample, contacts, {})
        assert command.status == "PROXQP_SOLVED"
        normal = {f: float(w[2]) for f, w in command.forces.items()}
        if expected is None:
            assert abs(normal["LF"] + normal["RF"] - weight) < 0.02 * weight     # standing still: the weight
        else:
            assert expected - 0.01 * weight < normal["RF"] <= expected + 1e-4 * weight   # the cap binds: half would be 0.5


def test_mesh_soles_stand_on_their_patch_corners(robots):
    """G1's soles are visual hulls, which MuJoCo meets with a plane at no more than four vertices of
    its choosing; each gets a box at its sole patch, so that standing 1 mm into the floor its contacts
    span the whole patch (the controller's CoP rectangle). Valkyrie's soles are boxes already and get
    none."""
    scene = load_scene("knee_knocker")
    for name, added in (("g1", 2), ("valkyrie", 0)):
        robot = robots(name)
        joints = {foot: contact_joint(robot.model, robot, foot) for foot in ("LF", "RF")}
        assert len(sole_boxes(robot, simulation_shapes(robot.model, robot.collision_model), joints)) == added
    robot = robots("g1")
    sim = build_model(robot, scene, np.full(robot.model.nv - 6, ARMATURE), lambda surface: 0.6, 0.6)
    model = sim.compile()
    data, where = mujoco.MjData(model), layout(model, sim.joint_names)
    q = robot.q0.copy()
    q[2] -= 1e-3
    data.qpos[:], data.qvel[:] = to_mujoco(q, np.zeros(robot.model.nv), where, model.nq, model.nv)
    mujoco.mj_forward(model, data)
    frames = robot.frame_positions(robot.q0)
    for foot in ("LF", "RF"):
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, sim.bodies[contact_joint(robot.model, robot, foot)])
        points = np.array([data.contact.pos[i] for i in range(data.ncon) if body in model.geom_bodyid[data.contact.geom[i]]])
        centre, half = frames[foot] + robot.sole_offset[foot], robot.sole_half_extents[foot]
        assert np.allclose(points[:, :2].min(axis=0), centre[:2] - half, atol=1e-3), foot
        assert np.allclose(points[:, :2].max(axis=0), centre[:2] + half, atol=1e-3), foot


def test_loaded_hand_presses_on_its_surface(robots):
    """A loaded hand in contact pushes with at least hand_press: set 10 N above what the QP chooses
    without it (the plan's hand force zero), the bound binds."""
    robot = robots("g1")
    control = control_model(robot, np.full(robot.model.nv - 6, ARMATURE), 1.0)
    nv = robot.model.nv
    sample = Sample(0.0, robot.q0, np.zeros(nv), np.zeros(nv), np.zeros(nv - 6),
                    {f: np.zeros(6) for f in ("LF", "RF", "LH", "RH")})
    up, side = np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0])
    contacts = [ActiveContact("LF", up, 0.6), ActiveContact("RF", up, 0.6), ActiveContact("LH", side, 0.6, np.zeros(3))]
    normal = []
    for press in (0.0, None):
        press = normal[0] + 10.0 if press is None else press
        controller = WholeBodyController(control, robot.torque_limit, SimulateOptions(hand_press=press))
        command = controller.command(robot.q0, np.zeros(nv), sample, contacts, {})
        assert command.status == "PROXQP_SOLVED"
        normal.append(float(command.forces["LH"] @ side))
    assert normal[0] >= -1e-6 and normal[1] >= normal[0] + 10.0 - 1e-4


@pytest.mark.parametrize("field, value", [("touchdown_window", -0.1), ("touchdown_ramp", -0.01), ("hold_after", -1.0),
                                          ("approach_depth", -0.01), ("hand_press", -1.0),
                                          ("cop_fraction", 1.2), ("friction_fraction", 0.0), ("control_period", 0.01)])
def test_bad_simulate_options_name_their_field(field, value):
    with pytest.raises(SpecError, match=f"SimulateOptions: {field}:"):
        SimulateOptions(**{field: value})
