"""Fast re-solves of a compiled conic problem: equality presolve plus a working set of rows.

After a small edit (a target or seed moved by a few cm) OCP (15) keeps its structure and nearly
its solution. Two things make the re-solve cheap:
  - `presolve.reduce_equalities` substitutes away the ~2.1k variables that equalities define
    (computed once per compiled problem, since Parameters only move right-hand sides);
  - most linear inequalities — reach polytope faces above all, ~80 % of the ~10.5k rows — are far
    from active, so Clarabel gets only the rows within `WORKING_MARGIN` of active in the previous
    solution, and then *every* row of the full problem is checked at the result:
      no row violated by more than `ROW_TOLERANCE`: the point is feasible for the full problem and
      optimal for a relaxation of it, hence optimal for the full problem — done;
      otherwise the violated rows (and their near neighbours) join the working set and it re-solves.
    The working set only grows, so this ends (`MAX_ROUNDS`, then the caller solves in full). An
    infeasible relaxation proves the full problem infeasible.
Constraint dual values are not recovered on this path (nothing downstream reads them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import NamedTuple

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .presolve import Reduction, reduce_equalities
from .solvers import CLARABEL_SETTINGS, SolveStatus

#: A linear row whose slack (in its own units, m for every family here) is below this joins the
#: working set of the next solve.
WORKING_MARGIN = 0.1
#: A row counts as satisfied up to this residual (m): far below verify's 1e-5 m tolerance.
ROW_TOLERANCE = 1e-7
#: Rounds of adding violated rows before giving up (the caller then solves the full problem).
MAX_ROUNDS = 4


@dataclass(frozen=True)
class ReducedData:
    """The equality reduction of a standard form (A, P) and what follows from it alone."""

    A: sp.csr_matrix                  # the standard form it was computed from
    P: sp.csr_matrix
    reduction: Reduction
    A_in: sp.csr_matrix               # the inequality and cone rows, A[zero:] @ M
    P_reduced: sp.csc_matrix          # upper triangle of Mᵀ P M


@dataclass
class WarmStart:
    """What a re-solve of one compiled problem keeps: its near-active linear rows (indices into
    the nonnegative-cone block) and, once computed, its equality reduction."""

    rows: np.ndarray
    reduced: ReducedData | None = field(default=None, repr=False)


class ActiveSetOutcome(NamedTuple):
    """How a Clarabel solve on a working set ended; `warm` (for the next re-solve) when OPTIMAL."""

    status: SolveStatus
    warm: WarmStart | None = None


def solve_full(problem: cp.Problem) -> ActiveSetOutcome:
    """Solve `problem` with Clarabel on all its rows, as a cold start of later re-solves.

    OPTIMAL comes with the warm start and the variables' values set; INFEASIBLE is certified; FAILED
    means Clarabel did not reach an optimal status.
    """
    data, chain, inverse = problem.get_problem_data(cp.CLARABEL, solver_opts=dict(CLARABEL_SETTINGS))
    A, b, q, P, dims = standard_form(data)
    solution = run_clarabel(sp.triu(P).tocsc(), q, A.tocsc(), b, dims, dims.nonneg)
    status = outcome(solution)
    if status is not SolveStatus.OPTIMAL:
        return ActiveSetOutcome(status)
    x = np.asarray(solution.x)
    slack = unpack(problem, chain, inverse, x, A, b, q, P, solution)
    return ActiveSetOutcome(status, WarmStart(near_active(slack, dims)))


def resolve(problem: cp.Problem, warm: WarmStart) -> ActiveSetOutcome:
    """Re-solve `problem` after its Parameters changed, from the working set of `warm`.

    As `solve_full`; INFEASIBLE is proven (a relaxation was infeasible), FAILED means: solve it in
    full instead.
    """
    data, chain, inverse = problem.get_problem_data(cp.CLARABEL, solver_opts=dict(CLARABEL_SETTINGS))
    A, b, q, P, dims = standard_form(data)
    zero, nonneg = dims.zero, dims.nonneg
    reduced = reduced_data(warm, A, P, zero)
    reduction, A_in, P_reduced = reduced.reduction, reduced.A_in, reduced.P_reduced
    b_eq, b_in = b[:zero], b[zero:]
    offset = reduction.T @ b_eq
    b_in_reduced = b_in - A[zero:] @ offset
    q_reduced = reduction.M.T @ (q + P @ offset)
    b_eq_reduced = b_eq[reduction.rows]
    cones = np.arange(nonneg, A_in.shape[0])
    rows = warm.rows
    for _ in range(MAX_ROUNDS):
        kept = np.concatenate([rows, cones])
        A_kept = sp.vstack([reduction.A_eq, A_in[kept]]).tocsc()
        reduced_dims = SimpleNamespace(zero=reduction.A_eq.shape[0], soc=dims.soc)
        solution = run_clarabel(P_reduced, q_reduced, A_kept, np.concatenate([b_eq_reduced, b_in_reduced[kept]]),
                                reduced_dims, len(rows))
        status = outcome(solution)
        if status is not SolveStatus.OPTIMAL:
            return ActiveSetOutcome(status)
        x = reduction.M @ np.asarray(solution.x) + offset
        slack = b - A @ x
        if slack[zero:zero + nonneg].min(initial=0.0) >= -ROW_TOLERANCE:
            unpack(problem, chain, inverse, x, A, b, q, P, solution)
            return ActiveSetOutcome(status, WarmStart(near_active(slack, dims), reduced))
        rows = np.union1d(rows, near_active(slack, dims))
    return ActiveSetOutcome(SolveStatus.FAILED)


def reduced_data(warm: WarmStart, A: sp.csr_matrix, P: sp.csr_matrix, zero: int) -> ReducedData:
    """The equality reduction of (A, P), cached in `warm` while their coefficients stay the same
    (the Parameters of OCP (15) only move b)."""
    cached = warm.reduced
    if cached is None or not (same_matrix(cached.A, A) and same_matrix(cached.P, P)):
        reduction = reduce_equalities(A[:zero])
        M = reduction.M
        warm.reduced = ReducedData(A.copy(), P.copy(), reduction, (A[zero:] @ M).tocsr(), sp.triu(M.T @ P @ M).tocsc())
    return warm.reduced


def standard_form(data: dict):
    A = sp.csr_matrix(data["A"])
    n = A.shape[1]
    P = sp.csr_matrix(data["P"]) if "P" in data else sp.csr_matrix((n, n))
    return A, data["b"], data["c"], P, data["dims"]


def same_matrix(a: sp.csr_matrix, b: sp.csr_matrix) -> bool:
    a, b = sp.csr_matrix(a), sp.csr_matrix(b)
    return (a.shape == b.shape and np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
            and np.array_equal(a.data, b.data))


def near_active(slack: np.ndarray, dims) -> np.ndarray:
    return np.flatnonzero(slack[dims.zero:dims.zero + dims.nonneg] < WORKING_MARGIN)


def outcome(solution) -> SolveStatus:
    """The SolveStatus of a Clarabel solution."""
    status = str(solution.status)
    if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        return SolveStatus.INFEASIBLE
    return SolveStatus.OPTIMAL if status == "Solved" else SolveStatus.FAILED


def unpack(problem, chain, inverse, x, A, b, q, P, solution) -> np.ndarray:
    """Hand the standard-form point x to CVXPY (variable values, objective); returns all slacks."""
    slack = b - A @ x
    result = SimpleNamespace(status=solution.status, obj_val=0.5 * x @ (P @ x) + q @ x, x=x, z=None, s=slack,
                             iterations=solution.iterations, solve_time=solution.solve_time)
    problem.unpack_results(result, chain, inverse)
    return slack


def run_clarabel(P, q, A, b, dims, nonneg: int):
    cones = [clarabel.ZeroConeT(dims.zero), clarabel.NonnegativeConeT(nonneg)]
    cones += [clarabel.SecondOrderConeT(k) for k in dims.soc]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for name, value in CLARABEL_SETTINGS.items():
        setattr(settings, name, value)
    return clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
