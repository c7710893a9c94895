"""Collision geometry from visual meshes, hands' contact patches, and hand targets projected onto the
surfaces they hold."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from planner_core.collision_shapes import robot_shapes, shape_vertices
from planner_core.errors import SpecError
from planner_core.robot import load_robot
from planner_core.robot.collision_geometry import MAX_HULL_VERTICES, hull_loss, hull_vertices, mesh_points
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence, plan_targets, sequence_from_table
from planner_core.surfaces import EDGE_MARGIN, beside_face, project_onto_face, surface_face

from conftest import ROBOT_NAMES, missing_models_reason, shared_robot_path


def _robot(name):
    if name in ("valkyrie", "ergocub") and shared_robot_path() is None:
        pytest.skip(missing_models_reason(name))
    return load_robot(name, search_path=shared_robot_path())


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_every_link_with_a_visual_mesh_has_collision_geometry(name):
    robot = _robot(name)
    covered = {obj.parentFrame for obj in robot.collision_model.geometryObjects}
    meshes = {obj.parentFrame for obj in robot.visual_model.geometryObjects if mesh_points(obj) is not None}
    missing = [robot.model.frames[f].name for f in meshes - covered]
    assert not missing, missing
    for shape in robot_shapes(robot):
        if shape.from_visual:
            assert len(shape_vertices(shape.shape)) <= MAX_HULL_VERTICES


def test_g1_hands_and_feet_get_their_visual_hulls():
    robot = _robot("g1")
    names = {shape.name for shape in robot_shapes(robot) if shape.from_visual}
    assert {"left_rubber_hand_0_hull", "right_rubber_hand_0_hull", "left_ankle_roll_link_0_hull",
            "right_ankle_roll_link_0_hull"} <= names
    # the sole comes from the foot's real shell now, not from the four 5 mm spheres at its corners
    assert robot.sole_half_extents["LF"][0] > 0.1


def test_decimated_hulls_lose_under_a_millimetre():
    robot = _robot("g1")
    worst = 0.0
    for obj in robot.visual_model.geometryObjects:
        points = mesh_points(obj)
        if points is not None and len(points) > 3 * MAX_HULL_VERTICES:
            vertices = hull_vertices(points)
            assert len(vertices) <= MAX_HULL_VERTICES
            worst = max(worst, hull_loss(points, vertices))
    print(f"G1: largest distance of a visual vertex outside its decimated hull {1e3 * worst:.2f} mm")
    assert worst < 1e-3


def test_collision_from_visual_pattern_matching_nothing_names_the_field(tmp_path):
    text = (load_robot("g1").profile_path.read_text()
            .replace('collision_from_visual = ["*_ankle_roll_link"', 'collision_from_visual = ["no_such_link"'))
    path = tmp_path / "g1.toml"
    path.write_text(text)
    with pytest.raises(SpecError) as error:
        load_robot(path)
    assert error.value.field == "collision_from_visual" and "no_such_link" in error.value.problem


def test_planned_hand_frame_off_its_patch_normal_is_refused(tmp_path):
    text = load_robot("g1").profile_path.read_text().replace("xyz = [0.04, -0.0314, 0.005]", "xyz = [0.06, -0.0314, 0.005]")
    path = tmp_path / "g1.toml"
    path.write_text(text)
    with pytest.raises(SpecError) as error:
        load_robot(path)
    assert "contact_patches" in str(error.value.field) and "normal line" in error.value.problem


#: Robots whose profiles give their hands contact patches, and the side their patch normals face
#: when standing: G1's (back of the hand) and Valkyrie's (forearm) outwards, ergoCub's (its palms'
#: heel pads) towards the body.
WITH_PATCHES = ["g1", "valkyrie", "ergocub"]
STANDING_SIDE = {"g1": 1.0, "valkyrie": 1.0, "ergocub": -1.0}


@pytest.mark.parametrize("name", WITH_PATCHES)
def test_patch_normals_face_sideways_when_standing(name):
    robot = _robot(name)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    for hand, side in (("LH", 1.0), ("RH", -1.0)):
        M = data.oMf[robot.contact_frame_id(hand)]
        assert STANDING_SIDE[name] * side * M.rotation[1, 2] > 0.9        # normal along ±y, out or in
        depth = data.oMf[robot.frame_ids[hand]].translation - M.translation
        assert np.allclose(depth, -robot.hand_patches[hand].depth * M.rotation[:, 2], atol=1e-9)


def test_talos_patch_is_the_outermost_face_of_its_gripper():
    """Talos's patches (robots/talos.toml) lie on the flat side of the gripper's base: at the standing
    pose no vertex of the gripper's visual meshes (every link the wrist carries) is beyond the patch's
    plane by more than 0.1 mm, and the vertices within 1 mm of that plane surround the patch point by
    at least 1.5 cm each way: the patch is on a face, not an edge or a corner."""
    robot = _robot("talos")
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.q0)
    for hand, side in (("LH", "left"), ("RH", "right")):
        patch = data.oMf[robot.contact_frame_id(hand)]
        carried = {model.getJointId(f"arm_{side}_7_joint"), model.getJointId(f"gripper_{side}_joint")}
        points = []
        for item in robot.visual_model.geometryObjects:
            local = mesh_points(item)
            if item.parentJoint in carried and local is not None:
                world = data.oMi[item.parentJoint] * item.placement
                points.append((local @ world.rotation.T + world.translation - patch.translation) @ patch.rotation)   # patch frame, z = normal
        points = np.vstack(points)
        assert points[:, 2].max() <= 1e-4, (hand, points[:, 2].max())
        face = points[points[:, 2] > -1e-3]
        assert face[:, 0].min() < -0.015 < 0.015 < face[:, 0].max() and face[:, 1].min() < -0.015 < 0.015 < face[:, 1].max(), hand


def test_projection_keeps_the_edge_margin_on_the_jamb_face():
    scene = load_scene("knee_knocker")
    surface = next(s for s in scene.surfaces if s.name == "left_jamb_inner")
    face = surface_face(scene, surface)
    assert face is not None and np.ptp(face[:, 0]) == pytest.approx(0.05)
    inside = project_onto_face([0.35, 0.33, 0.95], surface, face)
    assert np.allclose(inside, [0.35, 0.382, 0.95])
    clamped = project_onto_face([0.30, 0.30, 0.95], surface, face)       # before the jamb's front edge
    assert np.allclose(clamped, [0.325 + EDGE_MARGIN, 0.382, 0.95])
    ground = next(s for s in scene.surfaces if s.name == "ground")
    assert surface_face(scene, ground) is None


def test_a_patch_edge_margin_sets_where_its_target_is_projected(tmp_path):
    """A profile's `[contact_patches.HAND] edge_margin` (m) replaces EDGE_MARGIN for that hand's targets
    on a held face; it keys no cache (the reach polytopes stay valid) and its range is checked."""
    text = (Path(__file__).resolve().parents[1] / "robots" / "g1.toml").read_text()
    assert text.count('[contact_patches.LH]\n') == 1
    path = tmp_path / "g1.toml"
    path.write_text(text.replace('[contact_patches.LH]\n', '[contact_patches.LH]\nedge_margin = 0.007\n'))
    robot, default = load_robot(path), load_robot("g1")
    assert robot.hand_patches["LH"].edge_margin == 0.007 and robot.hand_patches["RH"].edge_margin == EDGE_MARGIN
    assert robot.source_digest == default.source_digest
    scene = load_scene("knee_knocker")
    table = {"robot": "g1", "environment": "knee_knocker",
             "segments": [{"duration": 3.0, "motion": {"LH": [0.30, 0.33, 0.95], "RH": [0.30, -0.33, 0.95]}},
                          {"duration": 3.0, "motion": {"LF": [0.1, 0.12, 0.0]}}]}
    sequence = sequence_from_table(table, Path("edge.seq.toml"))
    points = {hand: plan_targets(sequence, scene, r).hand_contacts[0]["LH"].point[0] for hand, r in (("edited", robot), ("g1", default))}
    assert points == pytest.approx({"edited": 0.325 + 0.007, "g1": 0.325 + EDGE_MARGIN})   # the jamb's back face at x 0.325
    assert plan_targets(sequence, scene, robot).hand_contacts[0]["RH"].point[0] == pytest.approx(0.325 + EDGE_MARGIN)
    for bad in ("-0.01", "0.5", '"wide"'):
        path.write_text(text.replace('[contact_patches.LH]\n', f'[contact_patches.LH]\nedge_margin = {bad}\n'))
        with pytest.raises(SpecError) as error:
            load_robot(path)
        assert "edge_margin" in str(error.value)


def test_a_hand_target_beside_the_jamb_face_does_not_hold_it():
    scene = load_scene("knee_knocker")
    surface = next(s for s in scene.surfaces if s.name == "left_jamb_inner")
    face = surface_face(scene, surface)
    assert beside_face([0.35, 0.33, 0.95], surface, face) == pytest.approx(0.0, abs=1e-12)
    assert beside_face([-0.6, 0.33, 0.95], surface, face) == pytest.approx(0.925)    # 0.925 m before its front edge
    robot = _robot("g1")
    table = {"robot": "g1", "environment": "knee_knocker",
             "segments": [{"duration": 3.0, "motion": {"LH": [-0.6, 0.33, 0.95]}}, {"duration": 3.0, "motion": {"LF": [0.1, 0.12, 0.0]}}]}
    planned = plan_targets(sequence_from_table(table, Path("beside.seq.toml")), scene, robot)
    assert planned.hand_contacts[0] == {} and "LH" not in planned.contacts[1]     # not projected onto the jamb


@pytest.mark.parametrize("name", WITH_PATCHES + ["talos"])
def test_hand_targets_put_the_patch_on_the_jamb(name):
    robot, scene = _robot(name), load_scene("knee_knocker")
    sequence = load_sequence(f"environments/sequences/{name}_knee_knocker.seq.toml", scene, robot)
    planned = plan_targets(sequence, scene, robot)
    holds = [(j, hand, contact) for j, contacts in enumerate(planned.hand_contacts) for hand, contact in contacts.items()]
    assert {hand for _, hand, _ in holds} == {"LH", "RH"}
    for j, hand, contact in holds:
        surface = planned.contacts[j + 1][hand]
        assert abs(float(surface.distance(contact.point))) < 1e-9
        frame_target = planned.targets[j][hand]
        assert np.allclose(frame_target, contact.point + robot.hand_patches[hand].depth * surface.normal)


@pytest.mark.parametrize("name", ["ergocub", "talos"])
def test_knee_knocker_changes_at_most_two_contacts_at_once(name):
    """ergoCub's and Talos's sequences let go of the left hand in a segment of their own: at no segment
    boundary do three contacts change (before, at t = 9 s the right hand landed as the left hand let go
    and the right foot lifted, and every slip of ergoCub's dynamic plan fell there; docs/tuning.md)."""
    robot, scene = _robot(name), load_scene("knee_knocker")
    planned = plan_targets(load_sequence(f"environments/sequences/{name}_knee_knocker.seq.toml", scene, robot), scene, robot)
    changes = [set(before) ^ set(after) for before, after in zip(planned.contacts, planned.contacts[1:])]
    assert max(len(c) for c in changes) <= 2, changes
    lift = next(j for j, c in enumerate(changes) if "RF" in c)     # the right foot leaves the ground
    assert changes[lift] == {"RF"} and "RH" in planned.contacts[lift + 1] and "LH" not in planned.contacts[lift]


@pytest.mark.slow
def test_g1_crossing_holds_the_jambs_with_its_hand_patches():
    """The G1 knee-knocker crossing (the dynamic stage, ~6-9 s on an idle 2-core machine): while a hand
    holds a jamb its contact patch is on the jamb's face (<= 5 mm) and faces it (<= 15 deg)."""
    from planner_core.dynamic import plan_dynamic
    from planner_core.kinematic import plan_kinematic
    from planner_core.verify_dynamic import verify_dynamic

    robot, scene = _robot("g1"), load_scene("knee_knocker")
    sequence = load_sequence("environments/sequences/g1_knee_knocker.seq.toml", scene, robot)
    plan = plan_dynamic(plan_kinematic(scene, robot, sequence), robot, scene)
    assert {span.frame for span in plan.contacts} >= {"LH", "RH"}
    report = verify_dynamic(plan, robot, scene)
    for name in ("patch_on_surface", "palm_facing", "hand_gap"):
        check = report.check(name)
        assert check.passed, (name, check.value, check.detail)
    assert report.check("patch_on_surface").value <= 0.005
    assert report.check("palm_facing").value <= np.radians(15.0)
