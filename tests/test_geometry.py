"""planner_core.geometry: Polytope (H- and V-rep), Ellipsoid, quaternion conversion.

Reference answers come from the unit cube (known by hand) and from scipy's ConvexHull / Delaunay
on random point clouds (seeded). Tolerances are stated per check, in metres (m^3 for volumes).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay
from scipy.spatial.transform import Rotation

from planner_core.geometry import CONTAINS_TOL, Ellipsoid, Polytope, chebyshev_ball, quat_wxyz_from_xyzw

#: Tolerance (m) of plane/vertex incidence on hulls of O(1 m) point clouds (float64 qhull output).
INCIDENCE_TOL = 1e-9

UNIT_CUBE = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])


def random_cloud(seed: int, n: int = 25) -> np.ndarray:
    """n points, not axis-aligned: a random anisotropic Gaussian cloud, shifted off the origin."""
    rng = np.random.default_rng(seed)
    scale = rng.uniform(0.2, 1.5, size=3)
    rotation = Rotation.random(random_state=seed).as_matrix()
    return (rng.normal(size=(n, 3)) * scale) @ rotation.T + rng.uniform(-2.0, 2.0, size=3)


def assert_same_point_sets(P: np.ndarray, Q: np.ndarray, tol: float) -> None:
    """P and Q hold the same points (any order): each point of one is within tol of one of the other."""
    assert P.shape == Q.shape, (P.shape, Q.shape)
    distances = np.linalg.norm(P[:, None, :] - Q[None, :, :], axis=2)
    assert distances.min(axis=1).max() <= tol
    assert distances.min(axis=0).max() <= tol


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Divergence theorem: positive iff every triangle is wound counter-clockwise seen from outside."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


# ----------------------------------------------------------------------------------- unit cube


def test_unit_cube_from_vertices_has_six_unit_faces_and_known_measures():
    cube = Polytope.from_vertices(UNIT_CUBE)
    # qhull returns 12 triangles; coplanar ones must be merged into the 6 faces
    assert cube.A.shape == (6, 3)
    assert np.allclose(np.linalg.norm(cube.A, axis=1), 1.0, atol=1e-15)
    expected = {(1, 0, 0, 1.0), (-1, 0, 0, 0.0), (0, 1, 0, 1.0), (0, -1, 0, 0.0), (0, 0, 1, 1.0), (0, 0, -1, 0.0)}
    got = {tuple(np.round(np.append(a, b), 12) + 0.0) for a, b in zip(cube.A, cube.b)}
    assert got == {tuple(float(v) for v in row) for row in expected}
    assert cube.volume == pytest.approx(1.0, abs=1e-12)
    centre, radius = cube.chebyshev
    assert radius == pytest.approx(0.5, abs=1e-9)
    assert np.allclose(centre, 0.5, atol=1e-9)
    assert_same_point_sets(np.asarray(cube.vertices), UNIT_CUBE, tol=1e-15)


def test_unit_cube_extra_points_on_edges_and_faces_are_not_vertices():
    # edge midpoints and face centres lie on the boundary but are not extreme points
    edges = [(UNIT_CUBE[i] + UNIT_CUBE[j]) / 2 for i in range(8) for j in range(i) if np.sum(UNIT_CUBE[i] != UNIT_CUBE[j]) == 1]
    faces = [np.where(np.arange(3) == k, v, 0.5) for k in range(3) for v in (0.0, 1.0)]
    cube = Polytope.from_vertices(np.vstack([UNIT_CUBE, edges, faces, [[0.5, 0.5, 0.5]]]))
    assert len(edges) == 12
    assert cube.A.shape == (6, 3)
    assert_same_point_sets(np.asarray(cube.vertices), UNIT_CUBE, tol=1e-15)
    assert cube.volume == pytest.approx(1.0, abs=1e-12)


def test_box_constructor_matches_hull_of_its_corners():
    lower, upper = np.array([-0.3, 0.2, 1.0]), np.array([0.5, 0.9, 1.25])
    box = Polytope.box(lower, upper)
    corners = np.array([[x, y, z] for x in (lower[0], upper[0]) for y in (lower[1], upper[1]) for z in (lower[2], upper[2])])
    assert_same_point_sets(np.asarray(box.vertices), corners, tol=1e-12)
    assert box.volume == pytest.approx(np.prod(upper - lower), rel=1e-12)
    centre, radius = box.chebyshev
    assert radius == pytest.approx(0.125, abs=1e-9)  # half the smallest extent (z: 0.25 m)
    # the largest ball is not unique along x, y; its centre must still be at z mid-height
    assert centre[2] == pytest.approx(1.125, abs=1e-9)
    assert np.all(lower + radius - 1e-9 <= centre) and np.all(centre <= upper - radius + 1e-9)


def test_unit_cube_contains_and_violation():
    cube = Polytope.from_vertices(UNIT_CUBE)
    assert cube.contains([0.5, 0.5, 0.5]) is True
    assert cube.contains([1.0, 1.0, 1.0]) is True            # on a corner: closed set
    assert cube.contains([1.0 + 0.5 * CONTAINS_TOL, 0.5, 0.5]) is True
    assert cube.contains([1.0 + 10 * CONTAINS_TOL, 0.5, 0.5]) is False
    assert cube.contains([0.5, -0.01, 0.5], tol=0.02) is True
    points = np.array([[0.5, 0.5, 0.5], [1.2, 0.5, 0.5], [0.5, -0.3, 1.1], [0.0, 0.0, 0.0]])
    assert cube.contains(points).tolist() == [True, False, False, True]
    assert np.allclose(cube.violation(points), [0.0, 0.2, 0.3, 0.0], atol=1e-12)


def test_h_rep_rows_are_normalised_so_offsets_are_metres():
    A = np.array([[2.0, 0, 0], [-3.0, 0, 0], [0, 5.0, 0], [0, -0.5, 0], [0, 0, 4.0], [0, 0, -1.0]])
    b = np.array([2.0, 0.0, 5.0, 0.0, 4.0, 0.0])   # the unit cube with scaled rows
    cube = Polytope(A, b)
    assert np.allclose(np.linalg.norm(cube.A, axis=1), 1.0, atol=1e-15)
    assert np.allclose(cube.b, [1, 0, 1, 0, 1, 0], atol=1e-15)
    assert cube.violation([[1.5, 0.5, 0.5]])[0] == pytest.approx(0.5, abs=1e-12)
    assert cube.volume == pytest.approx(1.0, abs=1e-12)


def test_polytope_arrays_are_read_only():
    cube = Polytope.from_vertices(UNIT_CUBE)
    for array in (cube.A, cube.b, cube.vertices):
        with pytest.raises(ValueError):
            array[0] = 7.0


def test_empty_polytope_has_negative_chebyshev_radius_no_vertices_and_zero_volume():
    # x <= 0 and x >= 0.1: empty
    A = np.vstack([np.eye(3), -np.eye(3), [[1.0, 0, 0], [-1.0, 0, 0]]])
    b = np.concatenate([np.ones(3), np.ones(3), [0.0, -0.1]])
    empty = Polytope(A, b)
    assert empty.chebyshev[1] == pytest.approx(-0.05, abs=1e-9)
    assert empty.vertices.shape == (0, 3)
    assert empty.volume == 0.0


def test_intersection_of_overlapping_cubes():
    a = Polytope.box([0, 0, 0], [1, 1, 1])
    b = Polytope.box([0.6, -1, 0.25], [2, 2, 2])
    both = a.intersection(b)
    assert both.volume == pytest.approx(0.4 * 1.0 * 0.75, rel=1e-12)
    assert both.chebyshev[1] == pytest.approx(0.2, abs=1e-9)


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.zeros((5, 2)), UNIT_CUBE[:, :2]])
def test_from_vertices_rejects_too_few_or_non_3d_points(bad):
    with pytest.raises(ValueError):
        Polytope.from_vertices(bad)


@pytest.mark.parametrize(
    "points",
    [
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.3, 0.7, 0]], dtype=float),      # flat square
        np.array([[t, 2 * t, -t] for t in np.linspace(0, 1, 6)], dtype=float),                    # a line
        np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1e-14)]),       # 1e-14 m thick
    ],
)
def test_from_vertices_rejects_flat_and_degenerate_hulls(points):
    with pytest.raises(ValueError, match="3-D volume"):
        Polytope.from_vertices(points)


# ---------------------------------------------------------------------------------- random hulls


@pytest.mark.parametrize("seed", range(6))
def test_random_hull_volume_vertices_and_h_rep_agree_with_scipy(seed):
    points = random_cloud(seed)
    hull = ConvexHull(points)
    poly = Polytope.from_vertices(points)
    assert poly.volume == pytest.approx(hull.volume, rel=1e-9)
    assert_same_point_sets(np.asarray(poly.vertices), points[hull.vertices], tol=1e-12)
    # every input point satisfies the H-rep, every vertex lies on >= 3 of its planes, every plane on >= 3 vertices
    slack = poly.b - points @ poly.A.T
    assert slack.min() >= -INCIDENCE_TOL
    on_plane = np.abs(poly.b - np.asarray(poly.vertices) @ poly.A.T) <= INCIDENCE_TOL
    assert on_plane.sum(axis=1).min() >= 3
    assert on_plane.sum(axis=0).min() >= 3
    # the V-rep recomputed from the H-rep alone (half-space intersection) is the same point set
    from_h = Polytope(poly.A, poly.b)
    assert_same_point_sets(np.asarray(from_h.vertices), points[hull.vertices], tol=1e-9)
    assert from_h.volume == pytest.approx(hull.volume, rel=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_random_hull_contains_matches_delaunay_point_location(seed):
    points = random_cloud(seed)
    poly = Polytope.from_vertices(points)
    rng = np.random.default_rng(100 + seed)
    lo, hi = points.min(axis=0), points.max(axis=0)
    queries = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), size=(4000, 3))
    reference = Delaunay(points).find_simplex(queries) >= 0
    # skip queries within 1e-7 m of the boundary, where the two float tests may legitimately differ
    clear = np.abs(np.max(queries @ poly.A.T - poly.b, axis=1)) > 1e-7
    assert reference.sum() > 100 and (~reference).sum() > 100  # both outcomes really exercised
    assert np.array_equal(poly.contains(queries)[clear], reference[clear])


@pytest.mark.parametrize("seed", range(4))
def test_chebyshev_ball_is_inside_and_touches_the_boundary(seed):
    poly = Polytope.from_vertices(random_cloud(seed))
    centre, radius = poly.chebyshev
    distances = poly.b - poly.A @ centre      # unit rows: distance to each plane
    assert radius > 0
    assert distances.min() == pytest.approx(radius, abs=1e-9)
    # optimality: no point of a fine sample has more clearance than the LP's ball
    rng = np.random.default_rng(seed)
    vertices = np.asarray(poly.vertices)
    weights = rng.dirichlet(np.ones(len(vertices)), size=20000)
    sample = weights @ vertices
    assert np.min(poly.b[None, :] - sample @ poly.A.T, axis=1).max() <= radius + 1e-9


def test_chebyshev_ball_function_on_a_simplex_with_known_inradius():
    # the corner simplex x, y, z >= 0, x + y + z <= 1 has inradius 1 / (3 + sqrt 3)
    A = np.array([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0], [1.0, 1.0, 1.0]])
    b = np.array([0.0, 0.0, 0.0, 1.0])
    centre, radius = chebyshev_ball(A, b)
    r = 1.0 / (3.0 + np.sqrt(3.0))
    assert radius == pytest.approx(r, abs=1e-9)
    assert np.allclose(centre, r, atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_faces_are_wound_outward(seed):
    poly = Polytope.from_vertices(random_cloud(seed))
    vertices, faces = poly.faces()
    assert faces.dtype == np.int32 and faces.shape[1] == 3
    assert signed_volume(vertices, faces) == pytest.approx(poly.volume, rel=1e-9)
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    centre = poly.chebyshev[0]
    outward = np.einsum("ij,ij->i", normals, vertices[faces].mean(axis=1) - centre)
    assert outward.min() > 0          # every single triangle, not just the total
    # each triangle's unit normal is one of the H-rep's planes
    unit = normals / np.linalg.norm(normals, axis=1)[:, None]
    assert np.max(unit @ poly.A.T, axis=1).min() >= 1 - 1e-9


def test_faces_of_the_unit_cube_cover_its_surface():
    vertices, faces = Polytope.from_vertices(UNIT_CUBE).faces()
    assert faces.shape == (12, 3)
    areas = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1)
    assert areas.sum() == pytest.approx(6.0, abs=1e-12)
    assert signed_volume(vertices, faces) == pytest.approx(1.0, abs=1e-12)


def test_inflated_pushes_every_face_out_by_the_margin():
    poly = Polytope.from_vertices(random_cloud(3))
    grown = poly.inflated(0.07)
    assert np.allclose(grown.A, poly.A, atol=0) and np.allclose(grown.b, poly.b + 0.07, atol=1e-15)
    assert grown.chebyshev[1] == pytest.approx(poly.chebyshev[1] + 0.07, abs=1e-9)
    assert grown.volume > poly.volume


@pytest.mark.parametrize("seed", range(3))
def test_volume_is_invariant_under_rigid_transforms(seed):
    points = random_cloud(seed)
    rotation = Rotation.random(random_state=50 + seed).as_matrix()
    moved = points @ rotation.T + np.array([3.0, -1.0, 0.5])
    a, b = Polytope.from_vertices(points), Polytope.from_vertices(moved)
    assert b.volume == pytest.approx(a.volume, rel=1e-9)
    assert b.chebyshev[1] == pytest.approx(a.chebyshev[1], abs=1e-9)
    assert len(b.A) == len(a.A)


# ------------------------------------------------------------------------------------ ellipsoid


def random_ellipsoid(seed: int) -> Ellipsoid:
    rng = np.random.default_rng(seed)
    rotation = Rotation.random(random_state=seed).as_matrix()
    C = rotation @ np.diag(rng.uniform(0.05, 1.0, size=3)) @ rotation.T
    return Ellipsoid(C, rng.uniform(-1, 1, size=3))


def unit_directions(n: int, seed: int) -> np.ndarray:
    u = np.random.default_rng(seed).normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1)[:, None]


@pytest.mark.parametrize("seed", range(4))
def test_ellipsoid_contains_scaled_boundary_points(seed):
    ellipsoid = random_ellipsoid(seed)
    u = unit_directions(500, seed)
    C, d = np.asarray(ellipsoid.C), np.asarray(ellipsoid.d)
    assert ellipsoid.contains((0.999 * u) @ C.T + d).all()
    assert not ellipsoid.contains((1.001 * u) @ C.T + d).any()
    assert ellipsoid.contains(d) is True
    assert ellipsoid.contains(d + 2 * C[:, 0]) is False


@pytest.mark.parametrize("seed", range(4))
def test_ellipsoid_support_is_the_max_over_its_points(seed):
    ellipsoid = random_ellipsoid(seed)
    C, d = np.asarray(ellipsoid.C), np.asarray(ellipsoid.d)
    directions = unit_directions(40, 10 + seed) * np.random.default_rng(seed).uniform(0.5, 3.0, size=(40, 1))
    support = ellipsoid.support(directions)
    # exact maximiser: x* = C (C a) / ||C a|| + d
    Ca = directions @ C
    maximisers = (Ca / np.linalg.norm(Ca, axis=1)[:, None]) @ C.T + d
    assert np.allclose(np.einsum("ij,ij->i", directions, maximisers), support, atol=1e-12)
    # and no sampled boundary point exceeds it
    boundary = unit_directions(20000, 99) @ C.T + d
    assert np.all((boundary @ directions.T).max(axis=0) <= support + 1e-12)
    assert np.all((boundary @ directions.T).max(axis=0) >= support - 0.05 * np.linalg.norm(Ca, axis=1))


def test_ellipsoid_volume_and_frozen_arrays():
    ellipsoid = Ellipsoid(np.diag([0.5, 1.0, 2.0]), np.zeros(3))
    assert ellipsoid.volume == pytest.approx(4.0 / 3.0 * np.pi, rel=1e-12)
    with pytest.raises(ValueError):
        ellipsoid.C[0, 0] = 3.0


# --------------------------------------------------------------------------------- quaternions


@pytest.mark.parametrize("seed", range(5))
def test_quat_wxyz_from_xyzw_matches_scipy_conventions(seed):
    rotation = Rotation.random(random_state=seed)
    xyzw = rotation.as_quat()                         # scipy, like Pinocchio: scalar last
    wxyz = quat_wxyz_from_xyzw(xyzw)
    assert np.allclose(wxyz, rotation.as_quat(scalar_first=True), atol=1e-15)
    assert np.allclose(Rotation.from_quat(wxyz, scalar_first=True).as_matrix(), rotation.as_matrix(), atol=1e-12)


def test_quat_wxyz_from_xyzw_on_named_rotations():
    assert np.array_equal(quat_wxyz_from_xyzw([0.0, 0.0, 0.0, 1.0]), [1.0, 0.0, 0.0, 0.0])
    half = np.sqrt(0.5)   # 90 degrees about z
    assert np.allclose(quat_wxyz_from_xyzw([0.0, 0.0, half, half]), [half, 0.0, 0.0, half], atol=0)
    with pytest.raises(ValueError):
        quat_wxyz_from_xyzw([0.0, 0.0, 1.0])


def test_an_inflated_polytope_knows_its_inscribed_ball_without_another_lp():
    wedge = Polytope.from_vertices([[0, 0, 0], [2, 0, 0], [0, 1, 0], [0, 0, 0.5], [2, 0, 0.5], [0, 1, 0.5]])
    for margin in (0.0, 0.03, 0.4, -0.05):
        carried = wedge.chebyshev and wedge.inflated(margin).chebyshev
        centre, radius = chebyshev_ball(wedge.A, wedge.b + margin)
        assert abs(carried[1] - radius) < 1e-9
        assert np.all(wedge.A @ carried[0] + carried[1] <= wedge.b + margin + 1e-9)   # the carried ball fits
