"""Kinematic stage (paper IV-B): motion sequence → region sequences → OCP (7) → timing → OCP (15).

`plan_kinematic(scene, robot, sequence)` plans from scratch and returns only a plan that passes the
independent checks (verify.py); `plan_verified` returns their report with it. `KinematicPlanner` plans without them (they take several warm re-plans' time) but
keeps what does not change between calls — IRIS regions per (frame, seed), the compiled CVXPY
Bézier problem per region layout and its near-active rows — so that the workbench's live loop
re-plans in tens of milliseconds after a target or seed moves. While the layout (region sequence and
points per segment) is unchanged, the time distribution of the first plan is kept, so OCP (7) is not
re-solved: only the Parameters (start and target points) of OCP (15) change, and it is re-solved on
a working set of rows (`active_set`). Should that fail, the whole pipeline runs again before any
infeasibility is reported; a new layout rebuilds everything.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from types import MappingProxyType

import cvxpy as cp
import numpy as np

from ..errors import InfeasibleError, SpecError
from ..frames import FRAMES
from ..iris import IrisOptions, Region
from ..reach import reach_polytopes
from ..scene import Scene
from ..sequence import MotionSequence, PlannedSequence, plan_targets
from ..checks import Report
from ..verify import verify_kinematic
from .active_set import WarmStart, resolve, solve_full
from .bezier_ocp import BezierOptions, BezierProblem, build_bezier
from .families import explain_infeasibility
from .layout import Layout, build_layout, frame_legs
from .polygonal import PolygonalOptions, build_polygonal
from .regions import FrameRegions
from .result import SCENE, SEQUENCE, BezierPiece, FrameTrajectory, KinematicPlan, PlacedSeed
from .solvers import KEPT, SolveStatus, solve_problem
from .timing import distribute_time

__all__ = ["KinematicOptions", "KinematicPlanner", "KinematicPlan", "VerifiedPlan", "plan_kinematic", "plan_verified"]


@dataclass(frozen=True)
class KinematicOptions:
    iris: IrisOptions = IrisOptions()
    #: Two regions count as connected when their intersection holds a ball of this radius (m).
    min_overlap: float = 0.02
    #: Automatic seeds placed per leg before the region sequencing gives up (0: none).
    auto_seeds: int = 40
    polygonal: PolygonalOptions = PolygonalOptions()
    bezier: BezierOptions = BezierOptions()
    #: Shortest piece, as a fraction of its segment.
    min_piece_fraction: float = 0.15


@dataclass
class KinematicPlanner:
    """Plans repeatedly for one scene and robot, reusing regions and compiled problems."""

    scene: Scene
    robot: object
    options: KinematicOptions = field(default_factory=KinematicOptions)
    _regions: dict = field(default_factory=dict)
    _compiled: tuple | None = None   # (layout key, BezierProblem, WarmStart, the regions it was built on)
    _reach: dict | None = None

    def plan(self, sequence: MotionSequence) -> KinematicPlan:
        started = time.perf_counter()
        planned = plan_targets(sequence, self.scene, self.robot)
        if self._reach is None:
            self._reach = reach_polytopes(self.robot)
        reach = self._reach
        frame_regions = self.grow_regions(planned)
        legs = {f: frame_legs(planned, f, frame_regions[f], self.options.auto_seeds) for f in FRAMES}
        offsets, regions = {}, []
        for frame in FRAMES:
            offsets[frame] = len(regions)
            regions.extend(frame_regions[frame].regions)
        layout = build_layout(planned, legs, offsets)
        iris_done = time.perf_counter()

        key = layout_key(layout, regions, sequence)
        timings = {"iris": iris_done - started, "polygonal": 0.0}
        solvers = {}
        built_on = regions
        if self._compiled is not None and self._compiled[0] == key:
            _, bezier, warm, built_on = self._compiled
            bezier.set_known(planned)
            solvers["polygonal"] = KEPT
            resolved = resolve(bezier.problem, warm)
            if resolved.status is SolveStatus.OPTIMAL:
                solvers["bezier"] = cp.CLARABEL
                self._compiled = (key, bezier, resolved.warm, built_on)
        if "bezier" not in solvers:
            # first plan of this layout, or the warm re-solve with the kept time distribution did
            # not succeed: run the whole pipeline (a fresh time distribution may well be feasible)
            polygonal_started = time.perf_counter()
            pieces, solvers["polygonal"], timings["polygonal_solver"] = self.time_distribution(sequence, layout, regions, reach)
            timings["polygonal"] = time.perf_counter() - polygonal_started
            bezier = build_bezier(planned, pieces, regions, reach, self.robot.knee_foot_length, self.options.bezier)
            solvers["bezier"], warm = self.solve_cold(bezier, layout)
            built_on = regions
            self._compiled = (key, bezier, warm, built_on)
        done = time.perf_counter()
        timings["bezier_solver"] = float(bezier.problem.solver_stats.solve_time or 0.0)
        timings["bezier"] = done - started - timings["iris"] - timings["polygonal"]
        timings["total"] = done - started
        return assemble_plan(sequence, planned, regions, frame_regions, offsets, bezier, built_on, timings=timings,
                             solvers=solvers, scene=self.scene, robot=self.robot)

    def time_distribution(self, sequence, layout: Layout, regions, reach) -> tuple[dict, str, float]:
        """Solve OCP (7) and distribute each segment's time over the frames' pieces; also the
        seconds spent inside the solver."""
        polygonal = build_polygonal(layout, regions, reach, self.robot.knee_foot_length, self.options.polygonal)
        solver = self.solve(polygonal.problem, "polygonal OCP (7)", polygonal.families, polygonal.equalities, layout)
        pieces = distribute_time(sequence, layout, polygonal.solution(), self.options.min_piece_fraction)
        return pieces, solver, float(polygonal.problem.solver_stats.solve_time or 0.0)

    def solve_cold(self, bezier: BezierProblem, layout: Layout) -> tuple[str, WarmStart]:
        """Solve a freshly built OCP (15) on all its rows; the near-active ones seed later re-solves."""
        outcome = solve_full(bezier.problem)
        if outcome.status is SolveStatus.INFEASIBLE:
            raise explain_infeasibility("Bézier OCP (15)", bezier.families, bezier.hard, len(layout.points_per_segment))
        if outcome.status is SolveStatus.FAILED:  # numerical trouble: the solver chain with its SCS fallback
            solver = self.solve(bezier.problem, "Bézier OCP (15)", bezier.families, bezier.hard, layout)
            return solver, WarmStart(np.arange(0))  # no working set known: re-solves add rows as needed
        return cp.CLARABEL, outcome.warm

    def solve(self, problem, stage: str, families, hard, layout: Layout) -> str:
        """Solve `problem` (stage `stage`) with the solver chain; the name of the solver that solved it."""
        outcome = solve_problem(problem, stage)
        if outcome.status is SolveStatus.INFEASIBLE:
            raise explain_infeasibility(stage, families, hard, len(layout.points_per_segment))
        return outcome.solver

    def grow_regions(self, planned: PlannedSequence) -> dict[str, FrameRegions]:
        """Regions of each frame from its default seeds (start, targets) and the extra seeds."""
        result = {}
        sequence = planned.sequence
        for frame in FRAMES:
            clearance = float(self.robot.clearance[frame])
            options = IrisOptions(**{**self.options.iris.__dict__, "clearance": clearance})
            grown = self.scene.inflated(clearance)
            cache = self._regions.setdefault(frame, ({}, {}, {}))
            regions = FrameRegions(frame, self.scene, options, self.options.min_overlap, grown=cache[0], overlaps=cache[1], auto=cache[2])
            seeds = [planned.start[frame]] + [t[frame] for t in planned.targets if frame in t]
            for point in seeds:
                if grown.obstacle_containing(point) is not None:
                    raise SpecError(sequence.path or "sequence", frame, f"{frame} at {np.round(point, 3).tolist()} (start pose or target) is within its clearance {clearance} m of an obstacle")
            for point in seeds:
                regions.hold(point)
            for point in self.scene.seeds:
                regions.add_seed(point, SCENE)
            for seed in sequence.seeds:
                if not seed.frames or frame in seed.frames:
                    regions.add_seed(seed.point, SEQUENCE)
            result[frame] = regions
        return result


def layout_key(layout: Layout, regions: list[Region], sequence: MotionSequence) -> tuple:
    """What the compiled problems depend on besides their Parameters: the region (object) of every
    edge, not its index, so that a region the paths do not use (a seed being dragged elsewhere)
    neither rebuilds them nor, by shifting the indices of later frames' regions, forces a rebuild."""
    return (
        layout.points_per_segment,
        tuple(tuple(id(regions[g]) for g in layout.frames[f].edge_regions) for f in FRAMES),
        tuple((s.duration, tuple(sorted(s.motion)), tuple(sorted(s.free))) for s in sequence.segments),
    )


def assemble_plan(sequence, planned, regions, frame_regions, offsets, bezier: BezierProblem, built_on, timings, solvers, scene, robot) -> KinematicPlan:
    """The plan; `built_on` is the region list `bezier` was built on, whose indices its pieces use
    (a kept problem's regions may sit at other indices of this plan's list)."""
    trajectories = {}
    for frame in FRAMES:
        own = frame_regions[frame].regions
        pieces = tuple(
            BezierPiece(t0=p.t0, t1=p.t1, region=offsets[frame] + own.index(built_on[p.region]), control_points=bezier.control_points(frame, k))
            for k, p in enumerate(bezier.pieces[frame])
        )
        trajectories[frame] = FrameTrajectory(frame, pieces)
    return KinematicPlan(
        robot=robot.name, environment=scene.name, sequence=sequence, planned=planned, regions=tuple(regions),
        frame_regions=MappingProxyType({f: tuple(range(offsets[f], offsets[f] + len(frame_regions[f].regions))) for f in FRAMES}),
        trajectories=MappingProxyType(trajectories), timings_s=MappingProxyType(timings),
        solvers=MappingProxyType(solvers),
        seeds=tuple(PlacedSeed(s.frame, s.point, s.origin, offsets[f] + s.region) for f in FRAMES for s in frame_regions[f].seeds),
    )


@dataclass(frozen=True)
class VerifiedPlan:
    """A plan from scratch and the independent checks it passed (verify_kinematic)."""

    plan: KinematicPlan
    report: Report


def plan_verified(scene: Scene, robot, sequence: MotionSequence, options: KinematicOptions | None = None) -> VerifiedPlan:
    """Plan the kinematic guides from scratch (see KinematicPlanner for repeated planning). The plan
    is returned only if it passes every independent check (verify_kinematic); otherwise an
    InfeasibleError names the failed checks (a solver's answer that is wrong is never returned)."""
    planner = KinematicPlanner(scene, robot, options or KinematicOptions())
    plan = planner.plan(sequence)
    report = verify_kinematic(plan, scene, robot, planner._reach)
    if not report.passed:
        failed = "; ".join(f"{c.name} ({c.frame}) {c.value:.3g} > {c.tolerance:.3g}" for c in report.failed[:6])
        raise InfeasibleError("kinematic plan", detail=f"the solved plan fails {len(report.failed)} independent "
                                                       f"checks: {failed}")
    return VerifiedPlan(plan, report)


def plan_kinematic(scene: Scene, robot, sequence: MotionSequence, options: KinematicOptions | None = None) -> KinematicPlan:
    """plan_verified(...).plan: a plan from scratch that passes every independent check."""
    return plan_verified(scene, robot, sequence, options).plan
