"""planner_core.mvie.inscribed_ellipsoid against CVXPY + Clarabel and against known answers.

The issue's bar: relative volume error <= 1e-4 against a tightly solved conic reference, and the
returned ellipsoid inside the polytope (support ||C a_i|| + a_i·d <= b_i + 1e-9).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planner_core.geometry import Polytope
from planner_core.mvie import _Barrier, inscribed_ellipsoid, sym_from_vec, vec_from_sym

#: Relative volume error allowed against the conic reference (the issue's bar).
VOLUME_RTOL = 1e-4
#: Containment tolerance (m) of the support-function test.
SUPPORT_TOL = 1e-9
#: Clarabel tolerances of the reference solve (its own error must be far below VOLUME_RTOL).
CLARABEL_TOL = dict(tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9, max_iter=500)


def mvie_reference(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max log det C  s.t.  ||C a_i|| + a_i·d <= b_i, C PSD — with CVXPY + Clarabel."""
    C = cp.Variable((3, 3), PSD=True)
    d = cp.Variable(3)
    constraints = [cp.norm(C @ A[i]) + A[i] @ d <= b[i] for i in range(len(b))]
    problem = cp.Problem(cp.Maximize(cp.log_det(C)), constraints)
    problem.solve(solver=cp.CLARABEL, **CLARABEL_TOL)
    assert problem.status == cp.OPTIMAL, problem.status
    return np.asarray(C.value), np.asarray(d.value)


def logdet(C: np.ndarray) -> float:
    sign, value = np.linalg.slogdet(C)
    assert sign > 0
    return float(value)


def strict_start(poly: Polytope, shrink: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """A ball at the Chebyshev centre, `shrink` times the inradius: strictly feasible."""
    centre, radius = poly.chebyshev
    return shrink * radius * np.eye(3), centre


def random_polytope(seed: int, n: int = 20) -> Polytope:
    rng = np.random.default_rng(seed)
    scale = rng.uniform(0.3, 2.0, size=3)
    rotation = Rotation.random(random_state=seed).as_matrix()
    points = (rng.uniform(-1.0, 1.0, size=(n, 3)) * scale) @ rotation.T + rng.uniform(-3.0, 3.0, size=3)
    return Polytope.from_vertices(points)


def assert_inside(C: np.ndarray, d: np.ndarray, A: np.ndarray, b: np.ndarray) -> None:
    support = np.linalg.norm(A @ C, axis=1) + A @ d
    assert np.max(support - b) <= SUPPORT_TOL, np.max(support - b)


def assert_symmetric_positive_definite(C: np.ndarray) -> None:
    assert np.allclose(C, C.T, atol=0)
    assert np.linalg.eigvalsh(C).min() > 0


# ------------------------------------------------------------------------- against the reference


@pytest.mark.parametrize("seed", range(5))
def test_random_hull_matches_cvxpy_clarabel(seed):
    poly = random_polytope(seed)
    A, b = np.asarray(poly.A), np.asarray(poly.b)
    result = inscribed_ellipsoid(A, b, *strict_start(poly))
    C_ref, d_ref = mvie_reference(A, b)

    assert_symmetric_positive_definite(result.C)
    assert_inside(result.C, result.d, A, b)
    volume, volume_ref = np.linalg.det(result.C), np.linalg.det(C_ref)
    assert abs(volume / volume_ref - 1.0) <= VOLUME_RTOL
    # the duality-gap certificate: optimum log det − ours <= gap (up to the reference's own accuracy)
    assert result.gap <= 1e-7 * (1 + 1e-12)
    assert logdet(C_ref) - logdet(result.C) <= result.gap + 1e-8
    # the MVIE is unique, so the centre agrees too (log det is flat at the optimum: sqrt(gap) scale)
    size = np.ptp(np.asarray(poly.vertices), axis=0).max()
    assert np.linalg.norm(result.d - d_ref) <= 1e-5 * size
    assert np.linalg.norm(result.C - C_ref) <= 1e-5 * np.linalg.norm(C_ref)


@pytest.mark.parametrize("gap", [1e-2, 1e-4])
def test_looser_gap_is_still_certified(gap):
    poly = random_polytope(11)
    A, b = np.asarray(poly.A), np.asarray(poly.b)
    result = inscribed_ellipsoid(A, b, *strict_start(poly), gap=gap)
    C_ref, _ = mvie_reference(A, b)
    assert result.gap <= gap * (1 + 1e-12)
    assert 0.0 <= logdet(C_ref) - logdet(result.C) + 1e-8 <= result.gap + 2e-8
    assert_inside(result.C, result.d, A, b)


def test_many_faced_polytope_matches_cvxpy_clarabel():
    # a 60-point cloud on an ellipsoid surface: many faces, all active near the optimum
    rng = np.random.default_rng(7)
    u = rng.normal(size=(60, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    poly = Polytope.from_vertices(u * [1.2, 0.6, 0.3] + [0.5, -0.2, 1.0])
    A, b = np.asarray(poly.A), np.asarray(poly.b)
    assert len(b) > 60
    result = inscribed_ellipsoid(A, b, *strict_start(poly, shrink=0.1))
    C_ref, _ = mvie_reference(A, b)
    assert abs(np.linalg.det(result.C) / np.linalg.det(C_ref) - 1.0) <= VOLUME_RTOL
    assert_inside(result.C, result.d, A, b)


def test_redundant_and_unnormalised_rows_do_not_change_the_answer():
    poly = random_polytope(3)
    A, b = np.asarray(poly.A), np.asarray(poly.b)
    reference = inscribed_ellipsoid(A, b, *strict_start(poly))
    # scale the rows by random positive factors and add planes far outside the polytope
    rng = np.random.default_rng(3)
    factors = rng.uniform(0.1, 10.0, size=len(b))
    far = rng.normal(size=(4, 3))
    A2 = np.vstack([A * factors[:, None], far])
    b2 = np.concatenate([b * factors, far @ poly.chebyshev[0] + 50.0 * np.linalg.norm(far, axis=1)])
    result = inscribed_ellipsoid(A2, b2, *strict_start(poly))
    assert np.linalg.det(result.C) == pytest.approx(np.linalg.det(reference.C), rel=VOLUME_RTOL)
    assert_inside(result.C, result.d, A, b)


# ---------------------------------------------------------------------------------- known answers


@pytest.mark.parametrize(
    "lower, upper",
    [([-1.0, -2.0, -3.0], [1.0, 2.0, 3.0]), ([0.3, -0.9, 0.0], [0.41, 0.9, 0.4]), ([-1.6, -0.8, 0.0], [1.6, 0.8, 2.1])],
)
def test_axis_box_gives_the_axis_ellipsoid_with_half_extents(lower, upper):
    lower, upper = np.array(lower), np.array(upper)
    box = Polytope.box(lower, upper)
    result = inscribed_ellipsoid(box.A, box.b, *strict_start(box))
    half = (upper - lower) / 2.0
    assert np.allclose(result.d, (upper + lower) / 2.0, atol=1e-6 * half.max())
    assert np.allclose(result.C, np.diag(half), atol=1e-5 * half.max())
    assert abs(np.linalg.det(result.C) / np.prod(half) - 1.0) <= 1e-6
    assert_inside(result.C, result.d, box.A, box.b)


@pytest.mark.parametrize("seed", range(3))
def test_answer_moves_with_a_rigid_transform_of_the_polytope(seed):
    # rotated, shifted box: the MVIE is R diag(half) R^T centred at the moved centre
    half = np.array([0.4, 0.15, 0.9])
    rotation = Rotation.random(random_state=seed).as_matrix()
    shift = np.random.default_rng(seed).uniform(-2.0, 2.0, size=3)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    poly = Polytope.from_vertices(corners @ rotation.T + shift)
    result = inscribed_ellipsoid(poly.A, poly.b, *strict_start(poly))
    expected = rotation @ np.diag(half) @ rotation.T
    assert np.allclose(result.C, expected, atol=1e-5)
    assert np.allclose(result.d, shift, atol=1e-6)


def test_regular_simplex_gives_its_inscribed_ball():
    # the MVIE of a regular tetrahedron is its insphere (symmetry), radius edge / sqrt(24)
    vertices = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    poly = Polytope.from_vertices(vertices)
    result = inscribed_ellipsoid(poly.A, poly.b, *strict_start(poly))
    radius = np.sqrt(8.0) / np.sqrt(24.0)
    assert np.allclose(result.C, radius * np.eye(3), atol=1e-5)
    assert np.allclose(result.d, 0.0, atol=1e-6)


def test_answer_does_not_depend_on_the_start():
    poly = random_polytope(4)
    centre, radius = poly.chebyshev
    a = inscribed_ellipsoid(poly.A, poly.b, 0.9 * radius * np.eye(3), centre)
    # a thin, tilted start ellipsoid near a vertex side of the centre
    rotation = Rotation.random(random_state=4).as_matrix()
    C0 = rotation @ np.diag([0.3, 0.05, 0.01]) * radius @ rotation.T
    d0 = centre + 0.3 * radius * rotation[:, 0]
    b = inscribed_ellipsoid(poly.A, poly.b, C0, d0)
    assert np.linalg.det(b.C) == pytest.approx(np.linalg.det(a.C), rel=VOLUME_RTOL)
    assert np.allclose(b.d, a.d, atol=1e-3)


# ----------------------------------------------------------------------------------- bad starts


@pytest.mark.parametrize(
    "C0, d0",
    [
        (0.1 * np.eye(3), np.array([5.0, 0.0, 0.0])),              # centre outside
        (np.diag([1.0, 0.5, 0.5]), np.zeros(3)),                  # touches x = ±1: not strictly inside
        (np.diag([1.5, 0.1, 0.1]), np.zeros(3)),                  # sticks out
        (np.diag([0.1, -0.1, 0.1]), np.zeros(3)),                 # not positive definite
        (np.zeros((3, 3)), np.zeros(3)),                          # degenerate
    ],
)
def test_start_not_strictly_feasible_raises_value_error(C0, d0):
    box = Polytope.box([-1, -1, -1], [1, 1, 1])
    with pytest.raises(ValueError, match="strictly inside"):
        inscribed_ellipsoid(box.A, box.b, C0, d0)


# ------------------------------------------------------------------------------ barrier internals


def test_symmetric_vectorisation_round_trips():
    C = np.array([[1.0, 0.2, -0.3], [0.2, 2.0, 0.5], [-0.3, 0.5, 3.0]])
    assert np.array_equal(sym_from_vec(vec_from_sym(C)), C)
    assert np.array_equal(vec_from_sym(C), [1.0, 2.0, 3.0, 0.2, -0.3, 0.5])


@pytest.mark.parametrize("mu", [1.0, 1e-3])
def test_barrier_gradient_and_hessian_match_finite_differences(mu):
    poly = random_polytope(2)
    barrier = _Barrier(np.asarray(poly.A), np.asarray(poly.b))
    centre, radius = poly.chebyshev
    rotation = Rotation.random(random_state=2).as_matrix()
    C = rotation @ np.diag([0.5, 0.3, 0.2]) * radius @ rotation.T
    x = np.concatenate([vec_from_sym(C), centre + 0.1 * radius])
    assert np.isfinite(barrier.value(x, mu))
    grad, hess = barrier.derivatives(x, mu)
    grad, hess = grad.copy(), hess.copy()
    h = 1e-6 * radius
    num_grad, num_hess = np.zeros(9), np.zeros((9, 9))
    for k in range(9):
        e = np.zeros(9)
        e[k] = h
        num_grad[k] = (barrier.value(x + e, mu) - barrier.value(x - e, mu)) / (2 * h)
        g_plus, _ = barrier.derivatives(x + e, mu)
        g_plus = g_plus.copy()
        g_minus, _ = barrier.derivatives(x - e, mu)
        num_hess[:, k] = (g_plus - g_minus) / (2 * h)
    assert np.allclose(grad, num_grad, rtol=1e-5, atol=1e-6 * np.abs(grad).max())
    assert np.allclose(hess, num_hess, rtol=1e-5, atol=1e-6 * np.abs(hess).max())
    assert np.allclose(hess, hess.T, atol=1e-9 * np.abs(hess).max())
