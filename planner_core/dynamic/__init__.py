"""Dynamic stage (paper IV-C): full-body Crocoddyl trajectory optimisation around the Bézier guides.

    plan = plan_dynamic(kin_plan, robot, scene, options=None, progress=None, cancel=None)

One shooting problem over the whole horizon (problem.py), solved with SolverBoxFDDP (solve.py) from
the paper's static guess or an IK warm start (initial.py); the result is a DynamicPlan (result.py)
whose report is measured on the output (extract.py). planner_core.verify_dynamic re-checks it
independently.

Cancellation: `cancel` is a callable returning bool or an object with `is_set()` (threading.Event).
It is polled after every solver iteration; a cancelled solve returns its last iterate with
`plan.status == "cancelled"` (a time-limited one: "time_limit"), not an exception. Bad options raise
SpecError; a crashing solver or a non-finite iterate raises SolverError.
"""

from __future__ import annotations

import time
from types import MappingProxyType

import numpy as np

from .extract import contact_spans, knots_from_solution, measure
from .initial import ik_configurations, ik_guess, static_guess
from .options import DEFAULT_FRICTION, DynamicOptions, DynamicWeights
from .problem import ProblemBuilder
from .result import ContactSpan, DynamicPlan, DynamicReport, FrameTracking
from .solve import Progress, is_cancelled, run_solver, set_openmp_threads

__all__ = ["plan_dynamic", "DynamicOptions", "DynamicWeights", "DynamicPlan", "DynamicReport", "ContactSpan",
           "FrameTracking", "DEFAULT_FRICTION"]

_RANK = {"converged": 0, "max_iterations": 1, "stalled": 2, "time_limit": 3, "cancelled": 4}


def plan_dynamic(kin_plan, robot, scene, options: DynamicOptions | None = None, progress: Progress | None = None,
                 cancel=None) -> DynamicPlan:
    """Solve the dynamic stage for `kin_plan` (see the module docstring)."""
    options = options or DynamicOptions()
    set_openmp_threads(options.threads)
    started = time.perf_counter()
    deadline = started + options.time_limit_s
    need_ik = options.initial_guess in ("ik", "best") or (options.collision and bool(scene.obstacles))
    builder = ProblemBuilder(kin_plan, robot, scene, options)
    configurations = ik_configurations(builder, robot) if need_ik else None
    dp = builder.build(collision_configurations=configurations)
    build_seconds = time.perf_counter() - started
    guesses = ("static", "ik") if options.initial_guess == "best" else (options.initial_guess,)
    outcomes = {}
    offset = 0
    for guess in guesses:
        if is_cancelled(cancel) and outcomes:
            break
        xs0, us0 = static_guess(dp) if guess == "static" else ik_guess(dp, robot, configurations)
        outcome = run_solver(dp, xs0, us0, options, progress, cancel, deadline, offset)
        outcomes[guess] = outcome
        offset += outcome.iterations
        if outcome.status == "cancelled":
            break
    chosen = min(outcomes, key=lambda g: (_RANK[outcomes[g].status], outcomes[g].cost if np.isfinite(outcomes[g].cost) else np.inf))
    best = outcomes[chosen]
    _, t, q, v, tau, forces, jumps = knots_from_solution(dp, best.xs, best.us)
    spans = contact_spans(kin_plan, options)
    numbers = measure(dp, kin_plan, robot, scene, options, t, q, v, tau, forces, jumps, spans)
    report = DynamicReport(
        status=best.status, converged=best.status == "converged", iterations=best.iterations, cost=best.cost,
        gap=best.gap, initial_guess=chosen,
        guesses=MappingProxyType({g: MappingProxyType({"status": o.status, "iterations": o.iterations, "cost": o.cost,
                                                        "seconds": o.seconds}) for g, o in outcomes.items()}),
        solve_seconds=float(sum(o.seconds for o in outcomes.values())), build_seconds=build_seconds, knots=len(t),
        collision_pairs=dp.collision_pairs, **numbers,
    )
    return DynamicPlan(
        robot=robot.name, environment=scene.name, t=t, q=q, v=v, tau=tau, contacts=spans,
        forces=MappingProxyType(forces), joint_names=tuple(robot.joint_names),
        armature=np.asarray(dp.model.armature[6:]).copy(), report=report, options=MappingProxyType(options.to_dict()),
    )
