"""A sweep worker: plans points one after the other, keeping loaded robots and their reach polytopes.

The runner wraps PointWorker in a Ray actor, so that a worker process loads each robot once
(Pinocchio model, coal geometry, reach polytopes: about 2 s for G1) and every later point of that
robot costs only its plan. Plans themselves start fresh at every point: a warm re-plan keeps the
time distribution and regions of the plan before it, so a point's result would depend on which
points its worker planned first.
"""

from __future__ import annotations

import json
import os
import socket
import tomllib
from dataclasses import dataclass
from typing import Any

from ..errors import SpecError
from .paths import PathError, dataclass_set, find_field
from .points import Point, PointInputs, apply_dynamic
from .stages import FEASIBLE, SKIPPED, STAGES, Context, StageOutcome, failure, run_stage


@dataclass(frozen=True)
class PointResult:
    """A point's row (column → value; see results.row_schema) and its plan JSON (None if no plan)."""

    row: dict
    plan_json: str | None


class PointWorker:
    """Runs `stages` on points; `threads` is what the dynamic solve may use (workers × threads ≤ cores)."""

    def __init__(self, stages: tuple[str, ...], robot_path: str | None, threads: int, preload: tuple[str, ...] = ()):
        """`preload`: robot references loaded now, as the worker starts, rather than at its first
        point (a robot that does not load is left to that point's row)."""
        self.stages = tuple(stages)
        self.robot_path = robot_path
        self.threads = int(threads)
        self._robots: dict[str, tuple[Any, dict]] = {}
        for reference in preload:
            try:
                self.robot(reference)
            except Exception:   # noqa: BLE001 - recorded in the row of every point that uses it
                pass

    def pid(self) -> int:
        return os.getpid()

    def robot(self, reference: str):
        """The robot and its reach polytopes, loaded once per worker."""
        if reference not in self._robots:
            from ..reach import reach_polytopes
            from ..robot import load_robot

            robot = load_robot(reference, search_path=self.robot_path)
            self._robots[reference] = (robot, reach_polytopes(robot))
        return self._robots[reference]

    def context(self, inputs: PointInputs) -> Context:
        from ..dynamic.options import DynamicOptions
        from ..scene import scene_from_table
        from ..sequence import check_sequence, sequence_from_table

        scene = scene_from_table(tomllib.loads(inputs.environment_toml), inputs.environment_path)
        sequence = sequence_from_table(tomllib.loads(inputs.sequence_toml), inputs.sequence_path)
        robot, reach = self.robot(sequence.robot)
        check_sequence(sequence, scene, robot)
        try:
            options = apply_dynamic(DynamicOptions.for_robot(robot), inputs.dynamic)
            threads = find_field(options, "threads")
            if threads is not None:
                options = dataclass_set(options, threads, self.threads)
        except PathError as error:
            raise SpecError(inputs.folder, "dynamic", str(error)) from None
        return Context(scene, robot, sequence, reach, options)

    def run(self, inputs: PointInputs) -> PointResult:
        """Plan one point through the stages; never raises (a failure is a status in the row)."""
        outcomes: dict[str, StageOutcome] = {}
        try:
            context = self.context(inputs)
        except Exception as error:   # inputs this robot refuses, a robot that does not load: the point's result
            context, outcomes[self.stages[0]] = None, failure(error)
        for stage in self.stages:
            if stage in outcomes:
                continue
            needs = STAGES[stage].needs
            if context is None or (needs is not None and outcomes[needs].status != FEASIBLE):
                outcomes[stage] = StageOutcome(SKIPPED, f"{needs or 'inputs'} not feasible")
            else:
                outcomes[stage] = run_stage(STAGES[stage], context, {k: v.product for k, v in outcomes.items()})
        plan = plan_json(outcomes)
        worker = f"{socket.gethostname()}:{os.getpid()}"
        return PointResult(point_row(inputs.point, outcomes, plan is not None, worker), plan)


def point_row(point: Point, outcomes: dict[str, StageOutcome], has_plan: bool, worker: str) -> dict:
    """The row of a point (see results.row_schema); stages missing from `outcomes` are skipped."""
    row = {"point": point.id, "index": point.index, **dict(point.values)}
    for stage, outcome in outcomes.items():
        row.update({f"{stage}.status": outcome.status, f"{stage}.reason": outcome.reason,
                    f"{stage}.detail": outcome.detail, f"{stage}.seconds": outcome.seconds,
                    f"{stage}.cpu_seconds": outcome.cpu_seconds})
        row.update({f"{stage}.{name}": value for name, value in outcome.figures.items()})
    row["plan"] = plan_file(point.id) if has_plan else ""
    row["worker"] = worker
    return row


def plan_file(point_id: str) -> str:
    """Where a point's plan file goes, relative to the results folder."""
    return f"plans/{point_id}.json"


def plan_json(outcomes: dict[str, StageOutcome]) -> str | None:
    """The plan file of a point: its kinematic plan and, when it ran, its dynamic plan."""
    from ..plan_io import plan_to_dict

    kinematic = outcomes.get("kinematic")
    if kinematic is None or kinematic.product is None:
        return None
    dynamic = outcomes.get("dynamic")
    return json.dumps(plan_to_dict(kinematic.product, dynamic.product if dynamic else None))
