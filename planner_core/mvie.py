"""Maximum-volume ellipsoid inscribed in a 3-D polytope — a dedicated barrier Newton solver.

    maximise  log det C
    s.t.      ||C a_i|| + a_i·d <= b_i     (i = 1..m),   C symmetric positive definite

for the ellipsoid {C u + d : ||u|| <= 1}. The problem has 9 variables (6 for C, 3 for d), so a
log-barrier Newton method on a 9×9 system solves it in about a millisecond (dozens of Newton
steps, each a handful of numpy calls), where CVXPY would spend
far longer rebuilding the conic problem at every IRIS iteration. The result is certified by the
barrier's duality gap: log det of the returned C is within `gap` of the optimum, so its volume is
within a relative `gap` of the maximal one (checked against CVXPY + Clarabel in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv

#: (row, column) of the 6 coordinates of a symmetric 3×3 matrix: diagonal first, then off-diagonal.
SYM_INDEX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
_BASIS = np.zeros((6, 3, 3))
for _k, (_i, _j) in enumerate(SYM_INDEX):
    _BASIS[_k, _i, _j] = _BASIS[_k, _j, _i] = 1.0


@dataclass(frozen=True)
class MvieResult:
    C: np.ndarray
    d: np.ndarray
    gap: float          # upper bound on (optimal log det) − (log det C)
    newton_steps: int


def sym_from_vec(c: np.ndarray) -> np.ndarray:
    return np.einsum("k,kij->ij", c, _BASIS)


def vec_from_sym(C: np.ndarray) -> np.ndarray:
    return np.array([C[i, j] for i, j in SYM_INDEX])


#: vec(E_k) of the symmetric basis matrices (9×6 duplication matrix D).
_DUP = _BASIS.reshape(6, 9).T


def _logdet_hessian_map() -> np.ndarray:
    """T (36×81) with vec(D^T (W⊗W) D) = T vec(outer(vec W, vec W)) for any 3×3 W."""
    T = np.zeros((36, 81))
    for n in range(81):
        probe = np.zeros(81)
        probe[n] = 1.0
        # kron(W, W)[3a+c, 3b+d] = W[a, b] W[c, d] = outer(vecW, vecW)[3a+b, 3c+d]
        outer = probe.reshape(3, 3, 3, 3)
        kron = outer.transpose(0, 2, 1, 3).reshape(9, 9)
        T[:, n] = (_DUP.T @ kron @ _DUP).reshape(36)
    return T


_LOGDET_HESS = _logdet_hessian_map()
#: Barrier weight reduction between centrings.
MU_FACTOR = 0.02


def _det3(c: list[float]) -> float:
    """det C of the symmetric 3×3 matrix with coordinates c, or 0 unless C ≻ 0 (Sylvester).

    Closed forms: numpy's batched linalg costs ~10 µs per call on a 3×3 matrix, more than the
    rest of a Newton step.
    """
    c00, c11, c22, c01, c02, c12 = c
    det = c00 * (c11 * c22 - c12 * c12) + c01 * (c02 * c12 - c01 * c22) + c02 * (c01 * c12 - c02 * c11)
    if c00 <= 0.0 or c00 * c11 - c01 * c01 <= 0.0 or det <= 0.0:
        return 0.0
    return det


def _inv3(c: list[float]) -> np.ndarray:
    """vec(C^-1) (row-major 3×3) of a positive definite symmetric C given by coordinates c."""
    c00, c11, c22, c01, c02, c12 = c
    m00 = c11 * c22 - c12 * c12
    m01 = c02 * c12 - c01 * c22
    m02 = c01 * c12 - c02 * c11
    m11 = c00 * c22 - c02 * c02
    m12 = c01 * c02 - c00 * c12
    m22 = c00 * c11 - c01 * c01
    det = c00 * m00 + c01 * m01 + c02 * m02
    return np.array([m00, m01, m02, m01, m11, m12, m02, m12, m22]) / det


class _Barrier:
    """F(x) = −log det C − μ Σ log(t_i² − ||C a_i||²), t_i = b_i − a_i·d; x = (vec C, d).

    The second-order-cone barrier −log(t² − ||u||²) is self-concordant (unlike −log(t − ||u||)),
    so damped Newton converges in few steps; its barrier parameter is 2 per constraint.
    Written for few numpy calls per Newton step: at m ≈ 10 constraints each call's overhead,
    not its arithmetic, is the cost. `value` keeps (u, t, g) of its point for `derivatives`.
    """

    def __init__(self, A: np.ndarray, b: np.ndarray):
        m = len(b)
        self.A = A
        self.b = b
        M = np.einsum("kpq,iq->ipk", _BASIS, A)             # C a_i = M_i c
        self.M = M.reshape(3 * m, 6)
        # (M_1^T u_1, …, M_m^T u_m) = u_stacked @ self.MT_block, one matmul for all constraints
        self.MT_block = np.zeros((3 * m, 6 * m))
        for i in range(m):
            self.MT_block[3 * i:3 * i + 3, 6 * i:6 * i + 6] = M[i]
        # w @ curvature = vec(Σ w_i blockdiag(M_i^T M_i, −a_i a_i^T)) (9×9 flattened)
        curvature = np.zeros((m, 9, 9))
        curvature[:, :6, :6] = np.einsum("ipk,ipl->ikl", M, M)
        curvature[:, 6:, 6:] = -np.einsum("ip,iq->ipq", A, A)
        self.curvature = curvature.reshape(m, 81)
        self.p = np.empty((m, 9))
        self.parameter = 2 * m
        self._point = None

    def value(self, x: np.ndarray, mu: float) -> float:
        """F(x, μ), or +inf outside the domain (C not positive definite or a cone left)."""
        c = x[:6].tolist()
        det = _det3(c)
        if det <= 0.0:
            return np.inf
        u = self.M @ x[:6]
        t = self.b - self.A @ x[6:]
        g = t * t - (u * u).reshape(-1, 3).sum(axis=1)
        if g.min() <= 0.0 or t.min() <= 0.0:
            return np.inf
        self._point = (x, c, u, t, g)
        return -np.log(det) - mu * np.log(g).sum()

    def derivatives(self, x: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray]:
        if self._point is None or self._point[0] is not x:
            self.value(x, mu)
        _, c, u, t, g = self._point
        W = _inv3(c)
        w = 1.0 / g
        p = self.p                                           # −½ ∂g_i/∂x = (M_i^T C a_i, t_i a_i)
        p[:, :6] = (u @ self.MT_block).reshape(-1, 6)
        p[:, 6:] = self.A * t[:, None]
        ps = p * w[:, None]
        grad = (2.0 * mu) * ps.sum(axis=0)
        grad[:6] -= _DUP.T @ W
        # −log det C: D^T (W⊗W) D;  cone curvature: 2 blockdiag(M_i^T M_i, −a_i a_i^T) / g_i
        hess = (4.0 * mu) * (ps.T @ ps) + (((2.0 * mu) * w) @ self.curvature).reshape(9, 9)
        hess[:6, :6] += (_LOGDET_HESS @ np.outer(W, W).reshape(81)).reshape(6, 6)
        return grad, hess


def barrier_weight(gap: float, constraints: int) -> float:
    """The barrier weight μ whose central point certifies duality gap `gap` (2 per cone)."""
    return gap / (2 * constraints)


def inscribed_ellipsoid(
    A: np.ndarray,
    b: np.ndarray,
    C0: np.ndarray,
    d0: np.ndarray,
    gap: float = 1e-7,
    start_mu: float = 1.0,
    max_newton: int = 200,
) -> MvieResult:
    """Solve the MVIE from a strictly feasible start ellipsoid (C0, d0), to duality gap `gap`.

    A (m×3) and b (m,) describe a bounded polytope; any strictly inside ellipsoid is a valid start
    (IRIS passes the previous iteration's ellipsoid, scaled). Raises ValueError when the start is
    not strictly feasible. `start_mu` is the first barrier weight: 1 from a rough start, smaller
    to continue from a point already near the optimum of the same polytope.
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    barrier = _Barrier(A, b)
    x = np.concatenate([vec_from_sym(C0), d0])
    if not np.isfinite(barrier.value(x, 1.0)):
        raise ValueError("the start ellipsoid is not strictly inside the polytope")
    final_mu = barrier_weight(gap, len(b))
    mu = max(start_mu, final_mu)
    steps = 0
    while steps < max_newton:
        last = mu <= final_mu
        # centring: damped Newton on F(·, μ) with a backtracking (Armijo) line search; the last
        # centring, which certifies the gap, is done to full precision
        tolerance = 1e-12 if last else 1e-8
        value = barrier.value(x, mu)
        while steps < max_newton:
            grad, hess = barrier.derivatives(x, mu)
            _, dx, info = dposv(hess, -grad)
            if info != 0:  # Hessian not numerically positive definite: fall back to least squares
                dx = -np.linalg.lstsq(hess, grad, rcond=None)[0]
            decrement = -grad @ dx
            steps += 1
            if decrement < tolerance:
                break
            step = 1.0
            while step > 1e-10:
                candidate = x + step * dx
                candidate_value = barrier.value(candidate, mu)
                if candidate_value <= value - 0.25 * step * decrement:
                    break
                step *= 0.5
            else:
                break
            x = candidate
            value = candidate_value
            if decrement < 1e-5 and step == 1.0 and not last:
                break  # quadratic convergence: the next decrement would be ~1e-10
        if last:
            break
        mu = max(mu * MU_FACTOR, final_mu)
    if not np.isfinite(barrier.value(x, mu)):
        raise ArithmeticError("MVIE iterate left the feasible set (numerical breakdown)")
    if not last:
        raise ArithmeticError(f"MVIE did not reach gap {gap} in {max_newton} Newton steps (is the polytope bounded?)")
    return MvieResult(C=sym_from_vec(x[:6]), d=x[6:].copy(), gap=barrier.parameter * mu, newton_steps=steps)
