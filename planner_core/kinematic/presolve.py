"""Substitute away the variables that equality rows define, keeping the problem sparse.

CVXPY's standard form of OCP (15) is `min ½xᵀPx + qᵀx  s.t.  A_eq x = b_eq, A_in x ⪯ b_in` with
~2.4k variables, ~2.1k of them pinned by equalities: auxiliary difference points, CVXPY's own
auxiliaries, known start/target points, fixed pieces, continuity. An interior-point solve pays for
all of them in every KKT factorisation. `reduce_equalities` eliminates them in passes; each pass takes,
per equality row, one variable that no other remaining equality row mentions, writes it as
x_c = (b_r − Σ_{j≠c} a_rj x_j) / a_rc, and substitutes. On the G1 knee-knocker six passes leave
~470 variables and ~170 equalities.

The coefficients of A do not depend on the problem's Parameters (they enter b and q only), so the
reduction is computed once per compiled problem; everything that depends on b_eq is carried as a
linear map of it: x = M y + T b_eq.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

#: Passes of substitution; the G1 knee-knocker needs six before nothing more is eliminable.
MAX_PASSES = 10
#: |coefficient| below which a variable is not used as a pivot (numerical safety).
MIN_PIVOT = 1e-8


@dataclass(frozen=True)
class Reduction:
    """x = M @ y + T @ b_eq for the reduced variables y, which must satisfy the remaining
    equalities A_eq @ y = b_eq[rows] (any redundancy among them is left to the solver)."""

    M: sp.csr_matrix
    T: sp.csr_matrix
    A_eq: sp.csr_matrix
    rows: np.ndarray


def reduce_equalities(A_eq: sp.spmatrix) -> Reduction:
    """Eliminate, pass by pass, variables that appear in exactly one remaining equality row.

    A pivot's variable appears in no other equality row, so substituting it leaves those rows as
    they are; removing pivot rows is what lets further variables qualify in the next pass."""
    n, total = A_eq.shape[1], A_eq.shape[0]
    M = sp.identity(n, format="csr")
    T = sp.csr_matrix((n, total))
    A = sp.csr_matrix(A_eq)
    remaining = np.arange(total)                    # original index of each row of A
    for _ in range(MAX_PASSES):
        rows, cols = pivots(A)
        if len(rows) == 0:
            break
        coef = np.asarray(A[rows, cols]).ravel()
        width = A.shape[1]
        kept = np.setdiff1d(np.arange(width), cols)
        keep = sp.csr_matrix((np.ones(len(kept)), (kept, np.arange(len(kept)))), shape=(width, len(kept)))
        place = sp.csr_matrix((np.ones(len(cols)), (cols, np.arange(len(cols)))), shape=(width, len(cols)))
        pick = sp.csr_matrix((np.ones(len(rows)), (np.arange(len(rows)), remaining[rows])), shape=(len(rows), total))
        scale = sp.diags(1.0 / coef)
        M_pass = (keep - place @ scale @ A[rows][:, kept]).tocsr()     # x_pass = M_pass y + T_pass b_eq
        T = (T + M @ (place @ scale @ pick)).tocsr()
        M = (M @ M_pass).tocsr()
        rest = np.setdiff1d(np.arange(A.shape[0]), rows)
        A, remaining = A[rest][:, kept].tocsr(), remaining[rest]
    return Reduction(M=M, T=T, A_eq=A, rows=remaining)


def pivots(A: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """(row, column) pairs: each column appears in its row only, at most one column per row."""
    columns = sp.csc_matrix(A)
    counts = np.diff(columns.indptr)
    single = np.flatnonzero(counts == 1)
    single = single[np.abs(columns.data[columns.indptr[single]]) > MIN_PIVOT]
    rows = columns.indices[columns.indptr[single]]
    rows, first = np.unique(rows, return_index=True)
    return rows, single[first]
