"""Robot profiles: loading, standing pose, frame choice, limits and profile errors."""

from __future__ import annotations

import math
import re
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from planner_core.errors import SpecError
from planner_core.robot import load_robot
from planner_core.frames import FEET, FRAMES, KNEE_OF
from planner_core.robot.model_files import ROBOT_PATH_ENV, robots_dir
from planner_core.scene import Start

from conftest import ROBOT_NAMES

MM = 1e-3


def profile_copy(tmp_path: Path, name: str, edit=lambda text: text) -> Path:
    """A temporary copy of a packaged profile, edited by `edit(text)`."""
    path = tmp_path / f"{name}.toml"
    path.write_text(edit((robots_dir() / f"{name}.toml").read_text()))
    return path


def replace_once(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, f"{old!r} should occur once in the profile"
    return text.replace(old, new)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_every_robot_loads_with_consistent_limits(robots, name):
    robot = robots(name)
    dof = robot.model.nv - 6
    assert robot.model.joints[1].shortname() == "JointModelFreeFlyer"
    assert len(robot.joint_names) == dof == len(robot.torque_limit) == len(robot.velocity_limit)
    assert np.all(robot.position_lower < robot.position_upper)
    assert np.all((robot.torque_limit > 0) & (robot.torque_limit < 2000))
    assert np.all((robot.velocity_limit > 0) & (robot.velocity_limit < 100))
    assert 20 < robot.mass < 200
    assert set(robot.frames) == set(FRAMES) == set(robot.clearance)
    assert len(robot.collision_model.geometryObjects) > 0 and len(robot.visual_model.geometryObjects) > 0
    assert not robot.q0.flags.writeable


def ground_distances(robot, q) -> dict[str, float]:
    """Signed distance (m) to the plane z = 0 of each collision object, computed by coal."""
    data = robot.create_data()
    geometry_data = robot.collision_model.createData()
    pin.updateGeometryPlacements(robot.model, data, robot.collision_model, geometry_data, q)
    ground = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    distances = {}
    for i, item in enumerate(robot.collision_model.geometryObjects):
        placement = geometry_data.oMg[i]
        result = coal.DistanceResult()
        distance = coal.distance(item.geometry, coal.Transform3s(placement.rotation, placement.translation),
                                 ground, coal.Transform3s(), coal.DistanceRequest(), result)
        distances[item.name] = (distance, item.parentJoint)
    return distances


@pytest.mark.parametrize("name", ROBOT_NAMES)
@pytest.mark.parametrize("start", [Start(xy=np.zeros(2), yaw=0.0), Start(xy=np.array([0.4, -0.3]), yaw=0.8)])
def test_standing_pose_soles_flat_on_the_ground_torso_upright(robots, name, start):
    robot = robots(name)
    q = robot.standing_configuration(start)
    assert np.allclose(q[:2], start.xy)
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, q)
    yaw = pin.rpy.rpyToMatrix(0.0, 0.0, start.yaw)
    for foot in FEET:
        placement = data.oMf[robot.frame_ids[foot]]
        centre = placement.translation + yaw @ robot.sole_offset[foot]
        half_length, half_width = robot.sole_half_extents[foot]
        for sx in (-1, 1):
            for sy in (-1, 1):
                corner = centre + sx * half_length * yaw[:, 0] + sy * half_width * yaw[:, 1]
                assert abs(corner[2]) < MM, f"{foot} sole corner at z = {corner[2]:.4f} m"
        assert robot.ankle_height[foot] == pytest.approx(placement.translation[2], abs=MM)
    torso_z = data.oMf[robot.frame_ids["T"]].rotation[:, 2]
    assert torso_z[2] > math.cos(1e-3)
    # Independent check with coal: the lowest collision geometry touches z = 0, nothing goes below.
    distances = ground_distances(robot, q)
    assert min(d for d, _ in distances.values()) > -MM
    for foot in FEET:
        sole_joint = robot.model.frames[robot.frame_ids[foot]].parentJoint
        below = [d for d, joint in distances.values() if joint in robot.model.subtrees[sole_joint]]
        assert min(below) == pytest.approx(0.0, abs=MM)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_standing_frames_follow_the_start(robots, name):
    robot = robots(name)
    at_origin = robot.frame_positions(robot.q0)
    start = Start(xy=np.array([1.0, 2.0]), yaw=-0.6)
    moved = robot.standing_frame_positions(start)
    rotation = pin.rpy.rpyToMatrix(0.0, 0.0, start.yaw)
    for frame in FRAMES:
        assert np.allclose(moved[frame], rotation @ at_origin[frame] + [*start.xy, 0.0], atol=1e-12)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_knee_foot_distance_is_constant(robots, name):
    robot = robots(name)
    data = robot.create_data()
    rng = np.random.default_rng(7)
    for foot in FEET:
        distances = []
        for q in robot.random_configurations(200, rng):
            positions = robot.frame_positions(q, data)
            distances.append(np.linalg.norm(positions[foot] - positions[KNEE_OF[foot]]))
        assert np.ptp(distances) < 1e-9
        assert distances[0] == pytest.approx(robot.knee_foot_length[foot], abs=1e-12)


def test_paper_foot_frame_is_rejected(tmp_path):
    """The paper's ankle-roll foot frame is not at a fixed distance from the knee on G1."""
    path = profile_copy(tmp_path, "g1", lambda t: replace_once(t, 'LF = "left_ankle_pitch_link"', 'LF = "left_ankle_roll_link"'))
    with pytest.raises(SpecError) as error:
        load_robot(path)
    assert error.value.field == "frames.LF" and "varies" in str(error.value)


def test_unknown_frame_lists_closest_model_frames(tmp_path):
    path = profile_copy(tmp_path, "g1", lambda t: replace_once(t, 'T = "torso_link"', 'T = "torso_lnk"'))
    with pytest.raises(SpecError) as error:
        load_robot(path)
    assert error.value.field == "frames.T"
    assert "torso_link" in error.value.problem and "closest model frame names" in error.value.problem


@pytest.mark.parametrize(
    "old, new, field",
    [
        ("planes = 30", 'planes = "thirty"', "reach.planes"),
        ("LK = 0.06 ", "LX = 0.06 ", "clearance.LX"),
        ("[standing]", "[standng]", "standng"),
        ("T = 0.15 ", "T = 150.0 ", "clearance.T"),
    ],
)
def test_bad_profile_field_is_named(tmp_path, old, new, field):
    path = profile_copy(tmp_path, "g1", lambda t: replace_once(t, old, new))
    with pytest.raises(SpecError) as error:
        load_robot(path)
    assert error.value.field == field
    assert str(path) in str(error.value)


def test_standing_joint_outside_limits_is_rejected(tmp_path):
    path = profile_copy(tmp_path, "g1", lambda t: replace_once(t, "left_knee_joint = 1.0471975512", "left_knee_joint = 3.5"))
    with pytest.raises(SpecError) as error:
        load_robot(path)
    assert error.value.field == "standing.joints" and "left_knee_joint" in error.value.problem


def test_missing_valkyrie_model_says_what_to_put_where(tmp_path, monkeypatch):
    monkeypatch.delenv(ROBOT_PATH_ENV, raising=False)
    with pytest.raises(SpecError) as error:
        load_robot("valkyrie", search_path=tmp_path)
    message = str(error.value)
    assert error.value.field == "urdf"
    assert "valkyrie/valkyrie_hands.urdf" in message and str(tmp_path) in message
    assert "--robot-path" in message and ROBOT_PATH_ENV in message


def test_ergocub_placeholder_torques_need_the_profile(tmp_path, robot_path):
    """Without the profile's [limits.torque], ergoCub's 1e9 URDF efforts are refused."""
    def drop_torques(text):
        start, end = text.index("[limits.torque]"), text.index("# Velocity limits")
        return text[:start] + text[end:]

    path = profile_copy(tmp_path, "ergocub", drop_torques)
    with pytest.raises(SpecError) as error:
        load_robot(path, search_path=robot_path)
    assert error.value.field == "limits.torque" and "1e+09" in error.value.problem


def test_ergocub_torque_limits_come_from_the_profile(robots):
    robot = robots("ergocub")
    torque = dict(zip(robot.joint_names, robot.torque_limit))
    assert torque["l_knee"] == torque["r_knee"] == 110.0
    assert torque["l_ankle_roll"] == 37.0 and torque["torso_pitch"] == 64.0
    assert not any(re.search("thumb|index|neck", name) for name in robot.joint_names)


def test_unknown_robot_name_lists_packaged_robots():
    with pytest.raises(SpecError) as error:
        load_robot("g2")
    assert "g1" in error.value.problem and "valkyrie" in error.value.problem


def test_profiles_are_not_model_copies():
    """Packaged robots ship only profiles and caches, never model files."""
    files = {p.suffix for p in robots_dir().iterdir() if p.is_file()}
    assert files <= {".toml", ".npz", ".py"}


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_dynamic_locked_joints_keep_the_frames_and_the_mass(robots, name):
    """The reduced robot of the dynamic stage: the profile's dynamic_locked_joints removed, every planned
    frame and collision object where it was at the standing pose, the same mass and per-joint limits."""
    robot = robots(name)
    reduced = robot.with_locked_joints(robot.dynamic_locked_joints)
    assert reduced.model.nv == robot.model.nv - len(robot.dynamic_locked_joints)
    assert set(reduced.joint_names) == set(robot.joint_names) - set(robot.dynamic_locked_joints)
    assert reduced.mass == pytest.approx(robot.mass, rel=1e-12)
    full = robot.frame_positions(robot.q0)
    for frame, position in reduced.frame_positions(reduced.q0).items():
        assert np.allclose(position, full[frame], atol=1e-12), frame
    limits = dict(zip(robot.joint_names, robot.torque_limit))
    assert all(limits[j] == value for j, value in zip(reduced.joint_names, reduced.torque_limit))
    placements, reduced_placements = _geometry_placements(robot), _geometry_placements(reduced)
    assert len(placements) == len(reduced_placements)
    assert all(np.allclose(a.homogeneous, b.homogeneous, atol=1e-12) for a, b in zip(placements, reduced_placements))


def _geometry_placements(robot) -> list:
    """World placements of the robot's collision objects at q0."""
    geometry_data = robot.collision_model.createData()
    pin.updateGeometryPlacements(robot.model, robot.create_data(), robot.collision_model, geometry_data, robot.q0)
    return list(geometry_data.oMg)


def test_valkyrie_profile_holds_its_neck_for_the_dynamic_stage(robots):
    robot = robots("valkyrie")
    assert robot.dynamic_locked_joints and all("Neck" in j or "neck" in j for j in robot.dynamic_locked_joints)
    assert set(robot.dynamic_locked_joints) <= set(robot.joint_names)     # the kinematic model keeps them
    assert not robots("g1").dynamic_locked_joints      # G1's wrists turn its hand patches to the jambs


def test_bad_dynamic_locked_joints_are_named(tmp_path, robots):
    path = profile_copy(tmp_path, "g1", lambda t: replace_once(t, 'model = "example-robot-data:g1"',
                                                               'model = "example-robot-data:g1"\ndynamic_locked_joints = ["*_wirst_*"]'))
    with pytest.raises(SpecError) as error:
        load_robot(path)
    assert error.value.field == "dynamic_locked_joints" and "*_wirst_*" in error.value.problem
    with pytest.raises(SpecError) as error:
        robots("g1").with_locked_joints(["left_wrist_rol_joint"])
    assert error.value.field == "model.locked_joints" and "left_wrist_roll_joint" in error.value.problem
