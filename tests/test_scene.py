"""planner_core.scene: the packaged environments, obstacle kinds, inflation and every kind of bad file.

Geometry tolerances are in metres. Bad files are written into tmp_path; each must raise a SpecError
whose `field` is the dotted path at fault and whose message names both that field and the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from planner_core.errors import PlannerError, SpecError
from planner_core.scene import Scene, environments_dir, load_scene

#: Incidence/containment tolerance (m) for vertices of obstacles read from a file.
VERTEX_TOL = 1e-9
PACKAGED = ("knee_knocker", "high_step_rail", "duck_beam")


def assert_same_point_sets(P: np.ndarray, Q: np.ndarray, tol: float) -> None:
    P, Q = np.asarray(P), np.asarray(Q)
    assert P.shape == Q.shape, (P.shape, Q.shape)
    distances = np.linalg.norm(P[:, None, :] - Q[None, :, :], axis=2)
    assert distances.min(axis=1).max() <= tol
    assert distances.min(axis=0).max() <= tol


def obstacle(scene: Scene, name: str):
    matches = [o for o in scene.obstacles if o.name == name]
    assert len(matches) == 1, [o.name for o in scene.obstacles]
    return matches[0]


def bounds(points) -> tuple[np.ndarray, np.ndarray]:
    points = np.asarray(points)
    return points.min(axis=0), points.max(axis=0)


# ------------------------------------------------------------------------- packaged environments


@pytest.mark.parametrize("name", PACKAGED)
def test_packaged_environment_loads_with_consistent_obstacles(name):
    scene = load_scene(name)
    assert scene.name == name
    assert scene.path == environments_dir() / f"{name}.toml"
    assert scene.margin == 0.0
    assert len(scene.obstacles) >= 2
    assert scene.surface("ground").normal.tolist() == [0.0, 0.0, 1.0]
    lower, upper = scene.domain_bounds
    assert np.all(upper > lower)
    for o in scene.obstacles:
        A, b, V = np.asarray(o.A), np.asarray(o.b), np.asarray(o.vertices)
        assert np.allclose(np.linalg.norm(A, axis=1), 1.0, atol=1e-12)
        assert len(V) >= 4 and o.polytope.volume > 0
        # H-rep and V-rep agree: every vertex satisfies every plane and lies on at least 3 of them,
        # and every plane carries at least 3 vertices (no redundant rows)
        slack = b - V @ A.T
        assert slack.min() >= -VERTEX_TOL, (o.name, slack.min())
        on_plane = np.abs(slack) <= VERTEX_TOL
        assert on_plane.sum(axis=1).min() >= 3, o.name
        assert on_plane.sum(axis=0).min() >= 3, o.name
        assert o.polytope.volume == pytest.approx(ConvexHull(V).volume, rel=1e-12)
    # every seed of the file is in the domain and outside every obstacle's interior
    for seed in scene.seeds:
        assert scene.domain.contains(seed)
        assert scene.obstacle_containing(seed) is None


def test_high_step_rail_top_lies_on_the_rails_top_face():
    from planner_core.surfaces import surface_face, surface_obstacle

    scene = load_scene("high_step_rail")
    surface = scene.surface("rail_top")
    assert scene.obstacles[surface_obstacle(scene, surface)].name == "rail"
    face = surface_face(scene, surface)
    assert len(face) == 4 and np.ptp(face[:, 1]) == pytest.approx(0.0332, abs=1e-4)   # 3.3 cm wide


def test_the_reserved_obstacle_names_are_the_simulations_geoms():
    from planner_core.scene import RESERVED_OBSTACLE_NAMES
    from planner_core.simulate.model import FLOOR

    assert FLOOR in RESERVED_OBSTACLE_NAMES


def test_packaged_names_are_the_files_present():
    assert sorted(p.stem for p in environments_dir().glob("*.toml")) == sorted(PACKAGED)


def test_unknown_packaged_name_is_a_spec_error_listing_the_known_ones():
    with pytest.raises(SpecError, match="knee_knocker") as info:
        load_scene("knee_knockr")
    assert info.value.field == "environment"
    assert "knee_knockr" in str(info.value)


def test_knee_knocker_obstacles_match_the_spec():
    scene = load_scene("knee_knocker")
    assert sorted(o.name for o in scene.obstacles) == ["header", "left_jamb", "right_jamb", "sill"]
    expected = {
        "sill": ([0.30, -0.9, 0.0], [0.41, 0.9, 0.40]),
        "left_jamb": ([0.325, 0.382, 0.0], [0.375, 0.9, 2.2]),
        "right_jamb": ([0.325, -0.9, 0.0], [0.375, -0.382, 2.2]),
        "header": ([0.325, -0.9, 1.85], [0.375, 0.9, 2.25]),
    }
    for name, (lower, upper) in expected.items():
        o = obstacle(scene, name)
        assert o.kind == "box"
        lo, hi = bounds(o.vertices)
        assert np.allclose(lo, lower, atol=1e-12), (name, lo)
        assert np.allclose(hi, upper, atol=1e-12), (name, hi)
        # an axis-aligned box: 8 corners, 6 axis planes, volume = product of extents
        assert len(o.vertices) == 8 and len(o.A) == 6
        assert np.allclose(np.abs(o.A).max(axis=1), 1.0, atol=1e-12)
        assert o.polytope.volume == pytest.approx(np.prod(np.subtract(upper, lower)), rel=1e-12)
    opening = bounds(obstacle(scene, "left_jamb").vertices)[0][1] - bounds(obstacle(scene, "right_jamb").vertices)[1][1]
    assert opening == pytest.approx(0.764, abs=1e-12)
    # clear height of the opening: header underside above the ground, sill top to header
    assert bounds(obstacle(scene, "header").vertices)[0][2] == pytest.approx(1.85, abs=1e-12)


def test_knee_knocker_domain_and_start():
    scene = load_scene("knee_knocker")
    lower, upper = scene.domain_bounds
    assert np.allclose(lower, [-1.6, -0.8, 0.0], atol=0) and np.allclose(upper, [1.6, 0.8, 2.1], atol=0)
    assert scene.domain.volume == pytest.approx(3.2 * 1.6 * 2.1, rel=1e-12)
    assert np.array_equal(scene.start.xy, [0.0, 0.0]) and scene.start.yaw == 0.0
    assert scene.seeds == ()   # the automatic cover places the seeds it needs (planner_core.free_space)
    assert "knee" in scene.description.lower()


def test_knee_knocker_surfaces_lie_on_the_obstacle_faces_and_face_the_opening():
    scene = load_scene("knee_knocker")
    assert [s.name for s in scene.surfaces] == ["ground", "sill_top", "left_jamb_inner", "right_jamb_inner"]
    for s in scene.surfaces:
        assert np.linalg.norm(s.normal) == pytest.approx(1.0, abs=1e-15)
    ground = scene.surface("ground")
    assert np.allclose(ground.point, 0.0) and np.allclose(ground.normal, [0, 0, 1])
    assert ground.distance([[0.2, 0.1, 0.75]])[0] == pytest.approx(0.75, abs=1e-15)

    def face_of(obstacle_name, surface):
        """The obstacle's face whose outward normal is the surface normal; the surface point is on it."""
        o = obstacle(scene, obstacle_name)
        rows = np.flatnonzero(np.asarray(o.A) @ surface.normal > 1 - 1e-12)
        assert len(rows) == 1, (obstacle_name, surface.name)
        row = rows[0]
        assert o.A[row] @ surface.point == pytest.approx(o.b[row], abs=1e-12)
        on_face = np.abs(np.asarray(o.vertices) @ o.A[row] - o.b[row]) <= 1e-12
        lo, hi = bounds(np.asarray(o.vertices)[on_face])
        assert np.all(lo - 1e-12 <= surface.point) and np.all(surface.point <= hi + 1e-12), surface.name

    sill_top = scene.surface("sill_top")
    assert np.allclose(sill_top.normal, [0, 0, 1]) and sill_top.point[2] == pytest.approx(0.40, abs=1e-12)
    face_of("sill", sill_top)
    left, right = scene.surface("left_jamb_inner"), scene.surface("right_jamb_inner")
    assert np.allclose(left.normal, [0, -1, 0]) and left.point[1] == pytest.approx(0.382, abs=1e-12)
    assert np.allclose(right.normal, [0, 1, 0]) and right.point[1] == pytest.approx(-0.382, abs=1e-12)
    face_of("left_jamb", left)
    face_of("right_jamb", right)
    centre_of_opening = np.array([0.35, 0.0, 1.1])
    for s in (left, right):
        assert s.distance(centre_of_opening) == pytest.approx(0.382, abs=1e-12)  # into the opening


def test_knee_knocker_obstacle_containing_names_the_right_obstacle():
    scene = load_scene("knee_knocker")
    assert scene.obstacle_containing([0.355, 0.0, 0.2]).name == "sill"
    assert scene.obstacle_containing([0.35, 0.5, 1.5]).name == "left_jamb"
    assert scene.obstacle_containing([0.35, -0.5, 1.5]).name == "right_jamb"
    assert scene.obstacle_containing([0.35, 0.0, 2.0]).name == "header"
    assert scene.obstacle_containing([0.355, 0.0, 0.4]) is None           # on the sill top: not interior
    assert scene.obstacle_containing([0.355, 0.0, 0.401]) is None
    assert scene.obstacle_containing([0.355, 0.0, 0.399]).name == "sill"
    assert scene.obstacle_containing([0.355, 0.0, 0.399], tol=0.002) is None


# ------------------------------------------------------------------------------ writing scenes

BASE = """\
name = "test_room"
description = "one block"

[domain]
lower = [-1.0, -1.0, 0.0]
upper = [1.0, 1.0, 2.0]

[[obstacles]]
name = "block"
kind = "box"
center = [0.5, 0.0, 0.5]
size = [0.2, 0.4, 1.0]

[[surfaces]]
name = "ground"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]

[start]
xy = [0.0, 0.0]
yaw = 0.0

[[seeds]]
point = [-0.5, 0.0, 1.0]
"""


def write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def edited(old: str, new: str) -> str:
    assert BASE.count(old) == 1, old
    return BASE.replace(old, new)


def test_base_scene_of_the_bad_file_tests_loads(tmp_path):
    scene = load_scene(write(tmp_path, BASE))
    assert scene.name == "test_room" and scene.path == tmp_path / "scene.toml"
    assert [o.name for o in scene.obstacles] == ["block"]
    lo, hi = bounds(scene.obstacles[0].vertices)
    assert np.allclose(lo, [0.4, -0.2, 0.0], atol=1e-12) and np.allclose(hi, [0.6, 0.2, 1.0], atol=1e-12)


def test_name_defaults_to_the_file_stem_and_optional_tables_to_empty(tmp_path):
    text = "[domain]\nlower = [0, 0, 0]\nupper = [1, 1, 1]\n"
    scene = load_scene(write(tmp_path, text, "bare_room.toml"))
    assert scene.name == "bare_room" and scene.description == ""
    assert scene.obstacles == () and scene.surfaces == () and scene.seeds == ()
    assert np.array_equal(scene.start.xy, [0.0, 0.0]) and scene.start.yaw == 0.0


OBSTACLE_2 = "\n[[obstacles]]\nname = \"thing\"\n"

BAD_FILES = {
    # id: (file text, field at fault, regex the problem must match)
    "missing_field": (edited("center = [0.5, 0.0, 0.5]\n", ""), "obstacles[0].center", "missing field"),
    "missing_name": (edited('name = "block"\n', ""), "obstacles[0].name", "missing field"),
    "missing_domain": (BASE.replace("[domain]\nlower = [-1.0, -1.0, 0.0]\nupper = [1.0, 1.0, 2.0]\n", ""), "domain", "missing field"),
    "wrong_type_vector": (edited("center = [0.5, 0.0, 0.5]", 'center = "middle"'), "obstacles[0].center", "expected a list"),
    "wrong_type_string": (edited('name = "block"', "name = 7"), "obstacles[0].name", "expected a string"),
    "wrong_type_number": (edited("yaw = 0.0", 'yaw = "north"'), "start.yaw", "finite number"),
    "wrong_type_element": (edited("size = [0.2, 0.4, 1.0]", 'size = [0.2, "0.4", 1.0]'), "obstacles[0].size", "finite numbers"),
    "unknown_seed_field": (edited("point = [-0.5, 0.0, 1.0]", 'point = [-0.5, 0.0, 1.0]\nlabel = "hand"'), "seeds[0].label", "unknown field"),
    "non_finite": (edited("size = [0.2, 0.4, 1.0]", "size = [0.2, nan, 1.0]"), "obstacles[0].size", "finite numbers"),
    "wrong_vector_length": (edited("size = [0.2, 0.4, 1.0]", "size = [0.2, 0.4]"), "obstacles[0].size", "expected 3 numbers, got 2"),
    "wrong_start_length": (edited("xy = [0.0, 0.0]", "xy = [0.0, 0.0, 0.0]"), "start.xy", "expected 2 numbers, got 3"),
    "zero_size_box": (edited("size = [0.2, 0.4, 1.0]", "size = [0.2, 0.0, 1.0]"), "obstacles[0].size", "positive"),
    "negative_size_box": (edited("size = [0.2, 0.4, 1.0]", "size = [-0.2, 0.4, 1.0]"), "obstacles[0].size", "positive"),
    "flat_polytope": (
        BASE + OBSTACLE_2 + 'kind = "polytope"\nvertices = [[0, 0.5, 1.5], [0.2, 0.5, 1.5], [0, 0.7, 1.5], [0.2, 0.7, 1.5]]\n',
        "obstacles[1].vertices", "flat or degenerate",
    ),
    "collinear_polytope": (
        BASE + OBSTACLE_2 + 'kind = "polytope"\nvertices = [[0, 0, 1.5], [0.1, 0, 1.5], [0.2, 0, 1.5], [0.3, 0, 1.5], [0.4, 0, 1.5]]\n',
        "obstacles[1].vertices", "flat or degenerate",
    ),
    "too_few_vertices": (
        BASE + OBSTACLE_2 + 'kind = "polytope"\nvertices = [[0, 0.5, 1.5], [0.2, 0.5, 1.5], [0, 0.7, 1.7]]\n',
        "obstacles[1].vertices", "at least 4 points",
    ),
    "non_3d_vertices": (
        BASE + OBSTACLE_2 + 'kind = "polytope"\nvertices = [[0, 0.5, 1.5], [0.2, 0.5], [0, 0.7, 1.5], [0, 0.5, 1.7]]\n',
        "obstacles[1].vertices[1]", "expected 3 numbers, got 2",
    ),
    "empty_vertices": (BASE + OBSTACLE_2 + 'kind = "polytope"\nvertices = []\n', "obstacles[1].vertices", "non-empty"),
    "missing_mesh_file": (BASE + OBSTACLE_2 + 'kind = "mesh"\npath = "meshes/nope.stl"\n', "obstacles[1].path", "not found"),
    "unknown_kind": (edited('kind = "box"', 'kind = "cylinder"'), "obstacles[0].kind", "unknown obstacle kind 'cylinder'"),
    "unknown_obstacle_field": (edited("size = [0.2, 0.4, 1.0]\n", "size = [0.2, 0.4, 1.0]\nrpw = [0, 0, 0]\n"), "obstacles[0].rpw", "unknown field"),
    "unknown_field_for_kind": (edited("size = [0.2, 0.4, 1.0]\n", "size = [0.2, 0.4, 1.0]\nvertices = [[0, 0, 0]]\n"), "obstacles[0].vertices", "unknown field"),
    "unknown_top_level_field": (BASE.replace("[[obstacles]]", "[[obstacle]]"), "obstacle", "unknown field"),
    "unknown_start_field": (edited("yaw = 0.0", "heading = 0.0"), "start.heading", "unknown field"),
    "unknown_domain_field": (edited("upper = [1.0, 1.0, 2.0]", "upper = [1.0, 1.0, 2.0]\nup = [0, 0, 1]"), "domain.up", "unknown field"),
    "seed_inside_obstacle": (BASE + "[[seeds]]\npoint = [0.5, 0.1, 0.9]\n", "seeds[1].point", "inside obstacle 'block'"),
    "seed_outside_domain": (edited("point = [-0.5, 0.0, 1.0]", "point = [-0.5, 0.0, 2.5]"), "seeds[0].point", "outside the domain"),
    "start_inside_obstacle": (edited("xy = [0.0, 0.0]", "xy = [0.55, -0.1]"), "start.xy", "inside obstacle 'block'"),
    "domain_upper_equal_lower": (edited("upper = [1.0, 1.0, 2.0]", "upper = [1.0, -1.0, 2.0]"), "domain.upper", "must exceed lower"),
    "domain_upper_below_lower": (edited("upper = [1.0, 1.0, 2.0]", "upper = [1.0, 1.0, -2.0]"), "domain.upper", "must exceed lower"),
    "invalid_toml": (edited("center = [0.5, 0.0, 0.5]", "center = [0.5, 0.0, 0.5"), "<file>", "not valid TOML"),
    "duplicate_obstacle_names": (BASE + '\n[[obstacles]]\nname = "block"\nkind = "box"\ncenter = [-0.5, 0.5, 0.2]\nsize = [0.1, 0.1, 0.1]\n', "obstacles[1].name", "duplicate obstacle name 'block'"),
    # a plane on an obstacle's edge (the old round rail's top line) or through it is no floor: the
    # contact checks would measure every link "below" it and never see the obstacle as touched
    "surface_on_an_edge": (BASE + '[[surfaces]]\nname = "edge"\npoint = [0.5, 0.2, 1.0]\nnormal = [0.0, 1.0, 1.0]\n',
                           "surfaces[1].point", "lies on no face of an obstacle .* obstacle 'block' reaches 0.9899 m behind it"),
    "surface_through_an_obstacle": (BASE + '[[surfaces]]\nname = "mid"\npoint = [0.0, 0.0, 0.5]\nnormal = [0.0, 0.0, 1.0]\n',
                                    "surfaces[1].point", "obstacle 'block' reaches 0.5000 m behind it"),
    "end_upper_below_lower": (BASE + "[end]\nlower = [0.7, -1.0, 0.0]\nupper = [0.7, 1.0, 2.0]\n", "end.upper", "must exceed lower on every axis"),
    "end_outside_domain": (BASE + "[end]\nlower = [1.5, -1.0, 0.0]\nupper = [2.0, 1.0, 2.0]\n", "end.lower", "lies outside the domain"),
    "unknown_end_field": (BASE + "[end]\nlower = [0.7, -1.0, 0.0]\nupper = [1.0, 1.0, 2.0]\nradius = 1\n", "end.radius", "unknown field"),
    "end_wrong_length": (BASE + "[end]\nlower = [0.7, -1.0]\nupper = [1.0, 1.0, 2.0]\n", "end.lower", "expected 3 numbers, got 2"),
    "reserved_obstacle_name": (edited('name = "block"', 'name = "floor"'), "obstacles[0].name", "'floor' is reserved"),
    "zero_surface_normal": (edited("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]"), "surfaces[0].normal", "non-zero"),
    "obstacles_not_an_array": (BASE.replace('[[obstacles]]\nname = "block"\nkind = "box"\ncenter = [0.5, 0.0, 0.5]\nsize = [0.2, 0.4, 1.0]\n', "").replace('name = "test_room"', 'name = "test_room"\nobstacles = 3'), "obstacles", "array of tables"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scene_file_raises_spec_error_naming_field_and_file(tmp_path, case):
    text, field, problem = BAD_FILES[case]
    path = write(tmp_path, text)
    with pytest.raises(SpecError, match=problem) as info:
        load_scene(path)
    error = info.value
    assert isinstance(error, PlannerError)
    assert error.field == field
    assert error.where == str(path)
    message = str(error)
    assert str(path) in message and field in message


def test_missing_scene_file_is_a_spec_error(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(SpecError, match="file not found") as info:
        load_scene(path)
    assert info.value.where == str(path) and info.value.field == "<file>"


def test_seed_error_names_the_obstacle_it_is_inside(tmp_path):
    text = BASE + '\n[[obstacles]]\nname = "shelf"\nkind = "box"\ncenter = [-0.5, 0.5, 1.2]\nsize = [0.4, 0.4, 0.1]\n'
    text += "[[seeds]]\npoint = [0.0, 0.0, 0.3]\n[[seeds]]\npoint = [-0.45, 0.55, 1.21]\n"
    with pytest.raises(SpecError) as info:
        load_scene(write(tmp_path, text))
    assert info.value.field == "seeds[2].point"
    assert "'shelf'" in str(info.value) and "'block'" not in str(info.value)


def test_start_clearance_is_checked_against_rotated_obstacles_and_only_up_to_one_metre(tmp_path):
    # a slab tilted 45 degrees about y whose footprint covers the start xy at z ~ 0.3..0.5
    tilted = '\n[[obstacles]]\nname = "ramp"\nkind = "box"\ncenter = [0.0, 0.0, 0.4]\nsize = [0.6, 0.3, 0.05]\nrpy = [0.0, 0.785398, 0.0]\n'
    with pytest.raises(SpecError, match="'ramp'") as info:
        load_scene(write(tmp_path, BASE + tilted))
    assert info.value.field == "start.xy"
    # the same slab raised above 1 m (START_CLEAR_HEIGHT): the robot's standing column is free
    high = tilted.replace("center = [0.0, 0.0, 0.4]", "center = [0.0, 0.0, 1.5]")
    assert load_scene(write(tmp_path, BASE + high, "high.toml")).obstacles[1].name == "ramp"
    # beside the start (footprint misses xy = 0): free as well
    beside = tilted.replace("center = [0.0, 0.0, 0.4]", "center = [0.0, 0.3, 0.4]")
    assert load_scene(write(tmp_path, BASE + beside, "beside.toml")).obstacles[1].name == "ramp"


# ------------------------------------------------------------------------------ obstacle kinds


def test_box_with_rpy_has_corners_rotated_by_fixed_axis_roll_pitch_yaw(tmp_path):
    rpy = np.array([0.3, -0.5, 1.1])
    centre, size = np.array([-0.4, 0.3, 1.2]), np.array([0.3, 0.2, 0.5])
    text = BASE + (
        '\n[[obstacles]]\nname = "tilted"\nkind = "box"\n'
        f"center = {centre.tolist()}\nsize = {size.tolist()}\nrpy = {rpy.tolist()}\n"
    )
    o = obstacle(load_scene(write(tmp_path, text)), "tilted")
    R = Rotation.from_euler("xyz", rpy).as_matrix()
    # the same rotation by hand: R = Rz(yaw) Ry(pitch) Rx(roll) (URDF convention)
    c, s = np.cos(rpy), np.sin(rpy)
    Rx = np.array([[1, 0, 0], [0, c[0], -s[0]], [0, s[0], c[0]]])
    Ry = np.array([[c[1], 0, s[1]], [0, 1, 0], [-s[1], 0, c[1]]])
    Rz = np.array([[c[2], -s[2], 0], [s[2], c[2], 0], [0, 0, 1]])
    assert np.allclose(R, Rz @ Ry @ Rx, atol=1e-15)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size / 2
    assert_same_point_sets(o.vertices, centre + corners @ R.T, tol=1e-12)
    # its faces are the rotated axes, at half the size from the centre
    for axis in range(3):
        for sign in (1.0, -1.0):
            row = np.flatnonzero(np.asarray(o.A) @ (sign * R[:, axis]) > 1 - 1e-12)
            assert len(row) == 1
            assert o.b[row[0]] - o.A[row[0]] @ centre == pytest.approx(size[axis] / 2, abs=1e-12)
    assert o.polytope.volume == pytest.approx(np.prod(size), rel=1e-12)


def icosphere_file(tmp_path: Path) -> tuple[Path, np.ndarray]:
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=1, radius=1.0)  # 42 vertices, 80 faces
    mesh.apply_scale([1.0, 0.6, 0.4])  # an ellipsoid-like, not symmetric under axis swaps
    (tmp_path / "meshes").mkdir()
    path = tmp_path / "meshes" / "pebble.stl"
    mesh.export(path)
    # STL stores float32: the file's own vertices are the reference
    return path, np.asarray(trimesh.load(path, force="mesh").vertices, dtype=float)


def mesh_scene_text(extra: str) -> str:
    return BASE + '\n[[obstacles]]\nname = "pebble"\nkind = "mesh"\npath = "meshes/pebble.stl"\n' + extra


def test_mesh_obstacle_is_the_convex_hull_of_the_transformed_mesh(tmp_path):
    _, mesh_vertices = icosphere_file(tmp_path)
    scale, position, rpy = 0.25, np.array([-0.5, -0.5, 1.4]), np.array([0.2, 0.4, -0.9])
    text = mesh_scene_text(f"scale = {scale}\nposition = {position.tolist()}\nrpy = {rpy.tolist()}\n")
    o = obstacle(load_scene(write(tmp_path, text)), "pebble")
    assert o.kind == "mesh"
    R = Rotation.from_euler("xyz", rpy).as_matrix()
    world = (mesh_vertices * scale) @ R.T + position
    # the hull contains every mesh vertex, and every hull vertex is a mesh vertex
    assert np.all(o.polytope.violation(world) <= VERTEX_TOL)
    distances = np.linalg.norm(np.asarray(o.vertices)[:, None, :] - world[None, :, :], axis=2)
    assert distances.min(axis=1).max() <= 1e-12
    assert o.polytope.volume == pytest.approx(ConvexHull(world).volume, rel=1e-9)
    # the icosphere is convex: all 42 vertices are on the hull
    assert len(o.vertices) == len(world) == 42
    on_plane = np.abs(np.asarray(o.b) - np.asarray(o.vertices) @ np.asarray(o.A).T) <= VERTEX_TOL
    assert on_plane.sum(axis=1).min() >= 3


def test_mesh_obstacle_with_per_axis_scale_and_no_rotation(tmp_path):
    _, mesh_vertices = icosphere_file(tmp_path)
    text = mesh_scene_text("scale = [0.1, 0.2, 0.3]\nposition = [-0.5, -0.5, 1.4]\n")
    o = obstacle(load_scene(write(tmp_path, text)), "pebble")
    lo, hi = bounds(o.vertices)
    half = np.abs(mesh_vertices).max(axis=0) * [0.1, 0.2, 0.3]
    assert np.allclose(hi, [-0.5, -0.5, 1.4] + half, atol=1e-9)
    assert np.allclose(lo, [-0.5, -0.5, 1.4] - half, atol=1e-9)


def test_mesh_path_is_relative_to_the_scene_file(tmp_path, monkeypatch):
    icosphere_file(tmp_path)
    path = write(tmp_path, mesh_scene_text("scale = 0.1\nposition = [-0.5, -0.5, 1.5]\n"))
    monkeypatch.chdir(tmp_path / "meshes")  # a cwd-relative lookup would look in meshes/meshes/
    assert obstacle(load_scene(path), "pebble").polytope.volume > 0


@pytest.mark.parametrize(
    "extra, field, problem",
    [
        ("scale = 0.0\n", "obstacles[1].scale", "positive"),
        ("scale = [0.1, -0.2, 0.3]\n", "obstacles[1].scale", "positive"),
        ("scale = [0.1, 0.2]\n", "obstacles[1].scale", "expected 3 numbers"),
        ("colour = \"grey\"\n", "obstacles[1].colour", "unknown field"),
    ],
)
def test_bad_mesh_fields_raise_spec_error(tmp_path, extra, field, problem):
    icosphere_file(tmp_path)
    path = write(tmp_path, mesh_scene_text(extra))
    with pytest.raises(SpecError, match=problem) as info:
        load_scene(path)
    assert info.value.field == field and str(path) in str(info.value)


def test_unreadable_mesh_file_is_a_spec_error_on_its_path(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "pebble.stl").write_bytes(b"this is not an STL file at all\n")
    path = write(tmp_path, mesh_scene_text(""))
    with pytest.raises(SpecError) as info:
        load_scene(path)
    assert info.value.field == "obstacles[1].path" and str(path) in str(info.value)


def test_polytope_obstacle_is_the_hull_of_its_vertices(tmp_path):
    vertices = [[-0.8, 0.4, 1.2], [-0.5, 0.4, 1.2], [-0.8, 0.8, 1.2], [-0.8, 0.4, 1.7], [-0.7, 0.5, 1.3]]
    text = BASE + OBSTACLE_2 + f'kind = "polytope"\nvertices = {vertices}\n'
    o = obstacle(load_scene(write(tmp_path, text)), "thing")
    assert o.kind == "polytope"
    assert_same_point_sets(o.vertices, np.array(vertices[:4]), tol=0)  # the 5th point is interior
    assert len(o.A) == 4
    assert o.polytope.volume == pytest.approx(0.3 * 0.4 * 0.5 / 6, rel=1e-12)


# ----------------------------------------------------------------------------------- inflation


def box_distance(points: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Euclidean distance (m) from points to an axis box (0 inside)."""
    return np.linalg.norm(np.maximum(np.maximum(lower - points, points - upper), 0.0), axis=1)


def test_inflated_scene_pushes_every_face_out_by_the_margin_and_leaves_the_original(tmp_path):
    scene = load_scene("knee_knocker")
    before = [(np.array(o.A), np.array(o.b), np.array(o.vertices)) for o in scene.obstacles]
    margin = 0.05
    grown = scene.inflated(margin)
    assert grown.margin == pytest.approx(margin) and scene.margin == 0.0
    assert grown.domain is scene.domain and grown.surfaces == scene.surfaces
    rng = np.random.default_rng(0)
    for o, g, (A, b, V) in zip(scene.obstacles, grown.obstacles, before):
        assert g.name == o.name and g.kind == o.kind
        assert np.array_equal(g.A, A) and np.allclose(g.b, b + margin, atol=1e-15)
        lower, upper = bounds(V)
        points = rng.uniform(lower - 2 * margin, upper + 2 * margin, size=(20000, 3))
        distance = box_distance(points, lower, upper)
        near = (distance > 0) & (distance < margin)
        assert near.sum() > 1000
        assert g.polytope.contains(points[near]).all(), o.name
        assert not o.polytope.contains(points[near]).any()
        # pushed by exactly the margin: anything farther than it from every face plane is out
        face_excess = np.max(points @ A.T - b, axis=1)
        assert not g.polytope.contains(points[face_excess > margin + 1e-9]).any()
        assert g.polytope.contains(points[face_excess <= margin - 1e-9]).all()
        # the inflated V-rep is the box grown by the margin on every side
        assert np.allclose(bounds(g.vertices)[0], lower - margin, atol=1e-9)
        assert np.allclose(bounds(g.vertices)[1], upper + margin, atol=1e-9)
    # the original scene is untouched
    for o, (A, b, V) in zip(scene.obstacles, before):
        assert np.array_equal(o.A, A) and np.array_equal(o.b, b) and np.array_equal(o.vertices, V)
    assert scene.obstacle_containing([0.355, 0.0, 0.43]) is None
    assert grown.obstacle_containing([0.355, 0.0, 0.43]).name == "sill"
    # margins add up
    assert grown.inflated(0.03).margin == pytest.approx(0.08, abs=1e-15)
    assert np.allclose(grown.inflated(0.03).obstacles[0].b, before[0][1] + 0.08, atol=1e-15)


def test_inflated_mesh_obstacle_keeps_its_shape_offset(tmp_path):
    icosphere_file(tmp_path)
    scene = load_scene(write(tmp_path, mesh_scene_text("scale = 0.2\nposition = [-0.5, -0.5, 1.4]\n")))
    o = obstacle(scene, "pebble")
    g = obstacle(scene.inflated(0.02), "pebble")
    # every original vertex pushed 0.0199 m along any unit direction stays inside the grown hull
    u = np.random.default_rng(1).normal(size=(len(o.vertices), 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    assert g.polytope.contains(np.asarray(o.vertices) + 0.0199 * u).all()
    assert g.polytope.chebyshev[1] == pytest.approx(o.polytope.chebyshev[1] + 0.02, abs=1e-9)


def test_negative_inflation_is_rejected():
    with pytest.raises(ValueError):
        load_scene("knee_knocker").inflated(-0.01)


def test_a_box_obstacle_knows_its_inscribed_ball_as_the_lp_finds_it():
    from planner_core.geometry import chebyshev_ball
    from planner_core.scene import read_obstacle
    from planner_core.spec import Fields

    table = {"name": "tilted", "kind": "box", "center": [0.3, -0.2, 0.5], "size": [0.4, 0.12, 0.9], "rpy": [0.3, -0.2, 0.7]}
    obstacle = read_obstacle(Fields(table, "env.toml", "obstacles[0]"), Path("."))
    centre, radius = obstacle.polytope.chebyshev
    _, solved = chebyshev_ball(obstacle.A, obstacle.b)
    assert radius == pytest.approx(solved, abs=1e-9) and radius == pytest.approx(0.06)
    assert np.all(obstacle.A @ centre + radius <= obstacle.b + 1e-9)
