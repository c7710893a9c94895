"""One loader for a plan's inputs — the motion sequence, the scene and the robot it names — used by the
command line, the workbench session and its dynamic job alike.

A sequence names its environment and robot (packaged names, or paths anchored at the sequence file);
an error while loading either is a SpecError naming the sequence file and its `environment` or `robot`
field. A plan document (planner_core.plan_io) carries its sequence, so it loads the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, TypeVar

from .errors import SpecError
from .kinematic.result import KinematicPlan
from .plan_io import kinematic_plan_from_dict, read_plan_document
from .robot import Robot, load_robot
from .robot.model_files import SearchPath
from .scene import Scene, load_scene
from .sequence import MotionSequence, check_sequence, parse_sequence, sequence_from_table

T = TypeVar("T")


@dataclass(frozen=True, eq=False)
class Inputs:
    """A motion sequence with the scene and the robot it names."""

    sequence: MotionSequence
    scene: Scene
    robot: Robot


@dataclass(frozen=True, eq=False)
class LoadedPlan:
    """A plan document (`document`, as read) with its inputs and its rebuilt kinematic plan."""

    inputs: Inputs
    plan: KinematicPlan
    document: dict


def load_inputs(sequence: MotionSequence, robot_path: SearchPath = None, reuse: Inputs | None = None) -> Inputs:
    """The scene and robot `sequence` names (models searched in `robot_path`, then $MCPLAN_ROBOT_PATH),
    keeping those of `reuse` that it names too."""
    where = sequence.path or "sequence"
    if reuse is not None and reuse.sequence.environment == sequence.environment:
        scene = reuse.scene
    else:
        scene = _named(where, "environment", lambda: load_scene(sequence.environment))
    if reuse is not None and reuse.sequence.robot == sequence.robot:
        robot = reuse.robot
    else:
        robot = _named(where, "robot", lambda: load_robot(sequence.robot, search_path=robot_path))
    return Inputs(sequence, scene, robot)


def read_inputs(path: str | Path, robot_path: SearchPath = None) -> Inputs:
    """Read a `*.seq.toml` file, load what it names and check the sequence against them."""
    inputs = load_inputs(parse_sequence(Path(path)), robot_path)
    check_sequence(inputs.sequence, inputs.scene, inputs.robot)
    return inputs


def load_plan(document: dict, where: str | Path, robot_path: SearchPath = None, reuse: Inputs | None = None) -> LoadedPlan:
    """The inputs and the kinematic plan of a plan document; `where` names it in errors; the scene
    and robot of `reuse` are kept where the document names the same ones (load_inputs)."""
    inputs = load_inputs(sequence_from_table(document["sequence"], Path(where)), robot_path, reuse=reuse)
    plan = kinematic_plan_from_dict(document, where, inputs.scene, inputs.robot)
    return LoadedPlan(inputs, plan, document)


def read_plan(path: str | Path, robot_path: SearchPath = None) -> LoadedPlan:
    """Read a plan JSON file (plan_io's format) and load it with its inputs."""
    return load_plan(read_plan_document(path), path, robot_path)


def _named(where: Path | str, field: str, load: Callable[[], T]) -> T:
    """`load()`, with a SpecError about the named file itself (not about a field inside it) reported
    at the sequence's `field`."""
    try:
        return load()
    except SpecError as error:
        if error.field == field:
            raise SpecError(where, field, error.problem) from None
        if error.field == "<file>":
            raise SpecError(where, field, f"{error.where}: {error.problem}") from None
        raise
