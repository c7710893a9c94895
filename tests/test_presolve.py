"""Equality presolve: every point of the reduced parametrisation satisfies the original equalities,
and each eliminated variable costs exactly one equality row."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_core.kinematic.presolve import reduce_equalities


def chained_equalities(rng: np.random.Generator, n: int, rows: int) -> sp.csr_matrix:
    """Sparse rows of 1–4 nonzeros, like definitions, continuity and pinned points."""
    A = sp.lil_matrix((rows, n))
    for r in range(rows):
        cols = rng.choice(n, size=rng.integers(1, 5), replace=False)
        A[r, cols] = rng.uniform(0.5, 2.0, size=len(cols)) * rng.choice([-1, 1], size=len(cols))
    return A.tocsr()


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_reduced_points_satisfy_the_original_equalities(seed):
    rng = np.random.default_rng(seed)
    n = 40
    A = chained_equalities(rng, n, 25)
    reduction = reduce_equalities(A)
    b = A @ rng.normal(size=n)         # a consistent right-hand side
    eliminated = A.shape[0] - len(reduction.rows)
    assert reduction.M.shape[1] == n - eliminated and eliminated > 0
    # every y solving the remaining equalities maps to a solution of the original ones
    A_red, b_red = reduction.A_eq.toarray(), b[reduction.rows]
    y = np.linalg.lstsq(A_red, b_red, rcond=None)[0] if len(b_red) else np.zeros(reduction.M.shape[1])
    rank = np.linalg.matrix_rank(A_red) if len(b_red) else 0
    null = np.linalg.svd(A_red)[2][rank:].T if len(b_red) else np.eye(reduction.M.shape[1])
    for _ in range(3):
        x = reduction.M @ (y + null @ rng.normal(size=null.shape[1])) + reduction.T @ b
        assert np.abs(A @ x - b).max() < 1e-8 * (1 + np.abs(b).max())
