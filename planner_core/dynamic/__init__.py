"""Dynamic stage (paper IV-C): full-body Crocoddyl trajectory optimisation around the Bézier guides.

    plan = plan_dynamic(kin_plan, robot, scene, options=None, progress=None, cancel=None)

One shooting problem over the whole horizon (nodes.py, layout.py, costs.py, contacts.py, collision.py,
problem.py), solved with Crocoddyl's SolverBoxFDDP or SolverFDDP (solve.py) from an IK warm start or
the paper's static guess (initial.py); the result is a DynamicPlan (result.py) whose report's figures
are planner_core.motion_metrics' of its knots (extract.py), the values of planner_core.verify_dynamic's
independent checks. `options=None` means the robot's defaults, `DynamicOptions.for_robot(robot)` (the
profile's `[dynamic_weights]`, `dynamic_locked_joints` and `[dynamic_options]`). Joints in
options.model.locked_joints are held at their standing value during the solve (locked.py); the plan is
always on the robot's full model.

Cancellation: `cancel` is a callable returning bool or an object with `is_set()` (threading.Event).
It is polled after every solver iteration; a cancelled solve returns its last iterate with
`plan.status == DynamicStatus.CANCELLED` (a time-limited one: TIME_LIMIT), not an exception. Bad options raise
SpecError; a crashing solver or a non-finite iterate raises SolverError.
"""

from __future__ import annotations

import time
from dataclasses import replace
from types import MappingProxyType

import numpy as np

from ..collision_shapes import obstacle_shapes, robot_shapes
from ..motion_metrics import PlanKnots, min_clearance
from .collision import pair_distances, pairs_at, pairs_within
from .extract import contact_spans, knots_from_solution, report_figures
from .initial import ik_configurations, ik_guess, static_guess, with_patch_rotations
from .locked import full_joint_values, full_knots
from .options import DEFAULT_FRICTION, DynamicOptions, DynamicWeights
from .layout import ProblemLayout, make_layout
from .problem import build, rebuild
from .result import ContactSpan, DynamicPlan, DynamicReport, DynamicStatus, FrameTracking
from .solve import Progress, SolveOutcome, is_cancelled, run_solver, run_warmup, set_openmp_threads

__all__ = ["plan_dynamic", "DynamicOptions", "DynamicWeights", "DynamicPlan", "DynamicReport", "DynamicStatus",
           "ContactSpan", "FrameTracking", "DEFAULT_FRICTION"]


def solve_with_pair_refinement(layout: ProblemLayout, start, options: DynamicOptions, progress, cancel,
                               deadline: float, offset: int):
    """Solve the problem `start()` gives from its guess, (dp, xs0, us0): the warm-up first (unless
    solver.warmup_scale is 1), then the full problem from its iterate. The collision pairs were chosen at the
    guess's configurations, which can be far from where the links go: after the warm-up, and then up to
    options.collision.rounds times after a solve, if the iterate brings a pair that has no barrier
    within collision.margin, add every pair within collision.activation of it, give the nodes whose
    pairs changed new models (problem.rebuild: in place, the other nodes are kept), and continue
    from the iterate, within the same iteration budget and deadline. Returns the last problem and the
    combined outcome. The problem comes from `start` so that nothing outside holds it (see
    plan_dynamic)."""
    dp, xs0, us0 = start()
    warmup = options.solver.warmup_scale < 1.0 and bool(dp.contact_costs)
    outcome = (run_warmup if warmup else run_solver)(dp, xs0, us0, options.solver, progress, cancel, deadline, offset)
    full_solves = 0 if warmup else 1
    for _ in range(options.collision.rounds + (1 if warmup else 0)):
        remaining = options.solver.max_iterations - outcome.iterations
        if outcome.status in (DynamicStatus.CANCELLED, DynamicStatus.TIME_LIMIT) or remaining < 1:
            break
        merged = _pairs_near(layout, dp, outcome.xs, options) if options.collision.rounds > 0 else None
        if merged is None and full_solves > 0:
            break
        if merged is not None:
            dp = rebuild(layout, dp, merged)
        outcome = outcome.then(run_solver(dp, outcome.xs, outcome.us, replace(options.solver, max_iterations=remaining), progress,
                                          cancel, deadline, offset + outcome.iterations))
        full_solves += 1
    if full_solves == 0 and outcome.status in (DynamicStatus.CONVERGED, DynamicStatus.STALLED):   # the budget ended with the warm-up
        outcome = replace(outcome, status=DynamicStatus.MAX_ITERATIONS)
    return dp, outcome


def _pairs_near(layout: ProblemLayout, dp, xs, options: DynamicOptions) -> list | None:
    """The problem's pairs plus every pair within collision.activation at the iterate `xs`, or None
    when every pair within collision.margin there already has a barrier."""
    configurations = [x[: dp.model.nq] for x in xs]
    distances = pair_distances(layout, configurations)
    violated = pairs_within(layout, distances, options.collision.margin)
    if all(set(v) <= set(old) for v, old in zip(violated, dp.pairs_per_node)):
        return None
    return [sorted(set(old) | set(new)) for old, new in zip(dp.pairs_per_node, pairs_within(layout, distances))]


def _preference(outcome: SolveOutcome) -> tuple[int, float]:
    """Sort key of the outcomes: converged first, then the lower cost."""
    return list(DynamicStatus).index(outcome.status), outcome.cost if np.isfinite(outcome.cost) else np.inf


def _solvers(options: DynamicOptions) -> tuple[str, ...]:
    """The solvers to try, in order: "auto" is BoxFDDP, then FDDP (torque barrier) if BoxFDDP stalls."""
    return ("boxfddp", "fddp") if options.solver.method == "auto" else (options.solver.method,)


def plan_dynamic(kin_plan, robot, scene, options: DynamicOptions | None = None, progress: Progress | None = None,
                 cancel=None) -> DynamicPlan:
    """Solve the dynamic stage for `kin_plan` (see the module docstring)."""
    options = DynamicOptions.for_robot(robot) if options is None else options
    set_openmp_threads(1)   # Eigen's products stay on one thread (see set_openmp_threads); the node loops use solver.threads
    started = time.perf_counter()
    deadline = started + options.solver.time_limit_s
    planning = robot.with_locked_joints(options.model.locked_joints) if options.model.locked_joints else robot
    need_ik = options.solver.initial_guess in ("ik", "best") or (options.collision.enabled and bool(scene.obstacles))
    shapes = robot_shapes(planning) if scene.obstacles else ()     # for every problem and the report
    layouts = {solver: make_layout(kin_plan, planning, scene, options, solver, shapes) for solver in _solvers(options)}
    configurations = ik_configurations(next(iter(layouts.values()))) if need_ik else None
    layouts = {solver: with_patch_rotations(layout, configurations) for solver, layout in layouts.items()}
    build_seconds = time.perf_counter() - started      # the layouts and the IK guess so far

    def start(solver: str, guess: str):
        """A problem for `solver` with the pairs near the guess's configurations, and the guess. Each
        solve gets its own problem, built when needed (the FDDP problem of "auto" only where BoxFDDP
        stalls) and dropped when no longer needed: one problem takes ~1.5 GB on ergoCub, and building
        one while another was alive took 10 s instead of 1-1.5 s (measured)."""
        nonlocal build_seconds
        begin = time.perf_counter()
        dp = build(layouts[solver], pairs_at(layouts[solver], configurations))
        build_seconds += time.perf_counter() - begin
        xs0, us0 = static_guess(dp) if guess == "static" else ik_guess(dp, configurations)
        return dp, xs0, us0

    guesses = ("static", "ik") if options.solver.initial_guess == "best" else (options.solver.initial_guess,)
    outcomes, chosen, dp = {}, None, None
    offset = 0
    for guess in guesses:
        for solver, layout in layouts.items():
            if is_cancelled(cancel) and outcomes:
                break
            key = (guess, solver)
            solved, outcomes[key] = solve_with_pair_refinement(layout, lambda: start(solver, guess), options,
                                                               progress, cancel, deadline, offset)
            offset += outcomes[key].iterations
            if chosen is None or _preference(outcomes[key]) < _preference(outcomes[chosen]):
                chosen, dp = key, solved
            solved = None                            # not alive during the next build, unless kept as dp
            if outcomes[key].status != DynamicStatus.STALLED:   # "auto": FDDP only where BoxFDDP stalled
                break
    return _assemble(kin_plan, robot, planning, scene, options, dp, outcomes, chosen, build_seconds, shapes)


def _assemble(kin_plan, robot, planning, scene, options, dp, outcomes, chosen, build_seconds, shapes) -> DynamicPlan:
    """The plan of the chosen solve on the robot's full model, with its report: the figures from the
    plan's knots (extract.report_figures), the clearance on the problem's robot, whose locked joints
    stand where the plan has them."""
    best = outcomes[chosen]
    solution = knots_from_solution(dp, best.xs, best.us)
    clearance = min_clearance(dp.model, shapes, obstacle_shapes(scene) if shapes else (), solution.t, solution.q)
    q, v, tau = full_knots(robot, planning, solution.q, solution.v, solution.a, solution.tau, solution.forces)
    spans = contact_spans(kin_plan, options)
    armature = full_joint_values(robot, planning, dp.model.armature[6:], options.model.armature)   # held joints: a = 0
    knots = PlanKnots(solution.t, q, v, tau, solution.forces, tuple(s.to_json_dict() for s in spans), armature)
    report = DynamicReport(
        status=best.status, converged=best.status == DynamicStatus.CONVERGED, iterations=best.iterations, cost=best.cost,
        gap=best.gap, initial_guess=chosen[0], solver=chosen[1], warmup_iterations=best.warmup,
        guesses=MappingProxyType({f"{g}/{solver}": MappingProxyType({"status": o.status, "iterations": o.iterations,
                                                                     "cost": o.cost, "seconds": o.seconds})
                                  for (g, solver), o in outcomes.items()}),
        solve_seconds=float(sum(o.seconds for o in outcomes.values())), build_seconds=build_seconds, knots=len(solution.t),
        collision_pairs=dp.collision_pairs, **report_figures(kin_plan, robot, scene, knots, clearance),
    )
    return DynamicPlan(
        robot=robot.name, environment=scene.name, t=solution.t, q=q, v=v, tau=tau, contacts=spans,
        forces=MappingProxyType(solution.forces), joint_names=tuple(robot.joint_names), armature=armature,
        report=report, options=MappingProxyType(options.to_dict()),
    )
