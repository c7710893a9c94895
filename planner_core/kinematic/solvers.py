"""The convex solvers of the kinematic OCPs — Clarabel, with SCS as the fallback — their settings, and
the outcome of a solve: a `SolveStatus`, kept apart from the name of the solver that decided it."""

from __future__ import annotations

from enum import StrEnum
from typing import NamedTuple

import cvxpy as cp

from ..errors import SolverError


class SolveStatus(StrEnum):
    """How a solve of a kinematic OCP ended (also a KinematicPlan's `status`)."""

    OPTIMAL = "optimal"        # a solution within the solver's tolerances
    INFEASIBLE = "infeasible"  # the solver certified that no solution exists
    FAILED = "failed"          # neither: numerical trouble, or a working set that did not settle


class SolveOutcome(NamedTuple):
    """`status` of a solve and `solver`, the name (cvxpy's: "CLARABEL", "SCS") of the solver that decided it."""

    status: SolveStatus
    solver: str


SOLVERS = (cp.CLARABEL, cp.SCS)
#: What `KinematicPlan.solvers` records for an OCP (7) kept from the previous plan.
KEPT = "kept (same layout)"
#: Gap 1e-6 and feasibility 1e-7: constraint residuals stay far below verify's 1e-5 m tolerance,
#: and Clarabel needs two fewer iterations than at its 1e-8 defaults. Iterative refinement of the
#: KKT solves is off: same objective to 1e-8 on the shipped sequences, ~25 % less time per solve
#: (a solve that fails without it falls back to SCS, recorded in the plan).
CLARABEL_SETTINGS = {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-7, "iterative_refinement_enable": False}
SCS_SETTINGS = {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 20000}


def solve_problem(problem: cp.Problem, stage: str) -> SolveOutcome:
    """Solve with Clarabel, falling back to SCS only when Clarabel fails numerically.

    Returns OPTIMAL with the solver that produced the accepted solution, or INFEASIBLE when a solver
    certifies infeasibility; raises SolverError naming `stage` when neither gives an optimal status.
    """
    status = None
    for solver in SOLVERS:
        try:
            problem.solve(solver=solver, **(CLARABEL_SETTINGS if solver == cp.CLARABEL else SCS_SETTINGS))
        except cp.error.SolverError:
            status = f"{solver} crashed"
            continue
        status = problem.status
        if status == cp.OPTIMAL or (status == cp.OPTIMAL_INACCURATE and solver == cp.SCS):
            return SolveOutcome(SolveStatus.OPTIMAL, solver)
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE, cp.UNBOUNDED):
            return SolveOutcome(SolveStatus.INFEASIBLE, solver)
    raise SolverError(stage, "/".join(SOLVERS), str(status))
