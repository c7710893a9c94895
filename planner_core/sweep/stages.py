"""The stages a sweep point runs, each one function from the point's inputs to a StageOutcome.

A stage runs where the stage it needs ended feasible (else it is "skipped"). Statuses:

    feasible        planned, and the independent verification passed
    infeasible      the planner proved it impossible (InfeasibleError; `reason` names the violation)
    check_failed    planned, but an independent check failed (`reason` names it)
    solver_failure  a solver crashed, or the dynamic solve did not converge
    invalid         the point's inputs are refused for this robot (SpecError, e.g. a target in a wall)
    error           anything else (the exception, with the end of its traceback in `detail`)
    skipped         the stage it needs did not end feasible

Adding a stage (e.g. `simulate`) is one function and one entry in STAGES.
"""

from __future__ import annotations

import re
import time
import traceback
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np

from ..checks import Report
from ..errors import InfeasibleError, SolverError, SpecError
from ..verify import SAMPLE_RATE_HZ, sample_frame

FEASIBLE = "feasible"
SKIPPED = "skipped"


@dataclass(frozen=True)
class Column:
    """A figure a stage reports: its column name (below the stage's), kind ("float", "int", "str"),
    and whether it is a wall time (which differs between runs of the same point)."""

    name: str
    kind: str
    timing: bool = False


@dataclass(frozen=True)
class Context:
    """A point's loaded inputs: scene, robot, sequence, the robot's reach polytopes and the dynamic
    options (the robot's, with the point's `dynamic.*` values and the worker's thread count)."""

    scene: Any
    robot: Any
    sequence: Any
    reach: Mapping
    dynamic_options: Any


@dataclass(frozen=True)
class StageOutcome:
    status: str
    reason: str = ""
    detail: str = ""
    figures: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    product: Any = None       # the plan, for the stages after it and the plan file
    seconds: float = 0.0      # wall time of the stage in its worker
    cpu_seconds: float = 0.0  # CPU time of the worker process meanwhile (all its threads)


@dataclass(frozen=True)
class Stage:
    name: str
    needs: str | None
    run: Callable[[Context, Mapping[str, Any]], StageOutcome]   # (context, earlier products by stage)
    figures: tuple[Column, ...]


def checked(report: Report, figures: dict, product) -> StageOutcome:
    """Feasible when every check of the verification passed, else check_failed naming them."""
    if report.passed:
        return StageOutcome(FEASIBLE, figures=MappingProxyType(figures), product=product)
    failed = [f"{c.name} {c.frame}".strip() for c in report.failed]
    detail = "; ".join(f"{c.name} {c.frame}: {c.value:.3g} (tolerance {c.tolerance:.3g}) {c.detail}".strip() for c in report.failed)
    return StageOutcome("check_failed", failed[0], detail, MappingProxyType(figures), product)


def obstacle_margin(plan, scene, robot) -> tuple[float, str]:
    """Smallest signed face distance (m) of any frame's curve, sampled at the verification's rate,
    to an obstacle grown by the frame's clearance: max_i (A_i x - b_i - clearance), negative inside,
    outside a lower bound on the Euclidean distance. Also "frame/obstacle" where it occurs."""
    times = np.append(np.arange(0.0, plan.duration, 1.0 / SAMPLE_RATE_HZ), plan.duration)
    best, where = np.inf, ""
    for frame, trajectory in plan.trajectories.items():
        points, _ = sample_frame(trajectory.pieces, times)
        clearance = float(robot.clearance[frame])
        for obstacle in scene.obstacles:
            margin = float(np.min(np.max(points @ obstacle.A.T - obstacle.b, axis=1))) - clearance
            if margin < best:
                best, where = margin, f"{frame}/{obstacle.name}"
    return best, where


def run_kinematic(context: Context, products: Mapping) -> StageOutcome:
    """A fresh plan (never a warm re-plan: a point's row must not depend on the points before it)."""
    from ..kinematic import plan_verified

    verified = plan_verified(context.scene, context.robot, context.sequence)
    plan = verified.plan
    margin, where = obstacle_margin(plan, context.scene, context.robot)
    figures = {"regions": len(plan.regions), "pieces": sum(len(t.pieces) for t in plan.trajectories.values()),
               "solver": plan.solvers.get("bezier", ""), "min_margin_m": margin, "min_margin_at": where,
               **{f"{stage}_seconds": float(plan.timings_s[stage]) for stage in ("iris", "polygonal", "bezier")}}
    return checked(verified.report, figures, plan)


def run_dynamic(context: Context, products: Mapping) -> StageOutcome:
    from ..dynamic import plan_dynamic
    from ..verify_dynamic import contact_targets, verify_dynamic

    kinematic = products["kinematic"]
    plan = plan_dynamic(kinematic, context.robot, context.scene, options=context.dynamic_options)
    r = plan.report
    figures = {"solver_status": r.status, "iterations": r.iterations, "cost": r.cost, "knots": r.knots,
               "max_torque_ratio": r.max_torque_ratio, "min_clearance_m": r.min_clearance_m,
               "min_clearance_pair": r.min_clearance_pair, "max_friction_violation": r.max_friction_violation,
               "max_contact_speed": r.max_contact_speed, "solve_seconds": r.solve_seconds, "build_seconds": r.build_seconds}
    if r.status != "converged":
        return StageOutcome("solver_failure", f"not converged ({r.status})", f"{r.status} after {r.iterations} iterations",
                            MappingProxyType(figures), plan)
    report = verify_dynamic(plan, context.robot, context.scene, targets=contact_targets(kinematic))
    return checked(report, figures, plan)


STAGES: Mapping[str, Stage] = MappingProxyType({stage.name: stage for stage in (
    Stage("kinematic", None, run_kinematic, (
        Column("regions", "int"), Column("pieces", "int"), Column("solver", "str"), Column("min_margin_m", "float"),
        Column("min_margin_at", "str"), Column("iris_seconds", "float", True), Column("polygonal_seconds", "float", True),
        Column("bezier_seconds", "float", True))),
    Stage("dynamic", "kinematic", run_dynamic, (
        Column("solver_status", "str"), Column("iterations", "int"), Column("cost", "float"), Column("knots", "int"),
        Column("max_torque_ratio", "float"), Column("min_clearance_m", "float"), Column("min_clearance_pair", "str"),
        Column("max_friction_violation", "float"), Column("max_contact_speed", "float"),
        Column("solve_seconds", "float", True), Column("build_seconds", "float", True))),
)})


def failure(error: BaseException) -> StageOutcome:
    """The outcome of a stage (or of loading the point's inputs) that raised `error`."""
    if isinstance(error, InfeasibleError):
        first = error.violations[0] if error.violations else None
        reason = f"{first.frame}: {strip_numbers(first.family)}" if first and first.frame else error.stage
        return StageOutcome("infeasible", reason, str(error))
    if isinstance(error, SolverError):
        return StageOutcome("solver_failure", f"{error.stage}: {error.status}", str(error))
    if isinstance(error, SpecError):
        return StageOutcome("invalid", strip_numbers(error.problem), str(error))
    tail = "".join(traceback.format_exception(error)[-3:]).strip()
    return StageOutcome("error", type(error).__name__, tail)


def strip_numbers(text: str) -> str:
    """A message without the coordinates it may carry (so that points group by it)."""
    return re.sub(r"\s+(from|to|at)?\s*\[[^\]]*\]", "", text).strip()


def run_stage(stage: Stage, context: Context, products: Mapping) -> StageOutcome:
    started, cpu = time.perf_counter(), time.process_time()
    try:
        outcome = stage.run(context, products)
    except Exception as error:   # a point that raises is a result (recorded with its error), not the end of the sweep
        outcome = failure(error)
    return replace(outcome, seconds=time.perf_counter() - started, cpu_seconds=time.process_time() - cpu)
