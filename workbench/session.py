"""The one shared session of the workbench: the current inputs, the latest plan, and the re-plan
worker. No viser here: the GUI and the scene listen to the session.

Live re-planning (docs/architecture.md): an edit only replaces the frozen MotionSequence and bumps a
generation counter; one worker thread plans the latest sequence (starting at most one plan per
`debounce_s`, so an edit after a pause is planned at once and a drag's burst is coalesced) with planner_core's KinematicPlanner, and publishes the result only if no newer edit
arrived meanwhile (latest edit wins). Listeners run on the worker thread.
"""

from __future__ import annotations

import threading
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Callable

import numpy as np

from planner_core.errors import InfeasibleError, PlannerError, SpecError
from planner_core.frames import FRAMES
from planner_core.inputs import Inputs, load_inputs
from planner_core.iris import IrisOptions, Region, grow_region
from planner_core.kinematic import KinematicPlan, KinematicPlanner
from planner_core.robot import Robot
from planner_core.robot.model_files import robots_dir
from planner_core.scene import Scene, environments_dir
from planner_core.sequence import MotionSequence, Segment, parse_sequence

DEFAULT_SEQUENCE = "g1_knee_knocker"
#: Plans start at most this often (s): an edit after a quiet spell is planned at once, the edits of a
#: dragged gizmo (many per second) are coalesced and their latest is planned.
DEBOUNCE_S = 0.03


def packaged_robots() -> list[str]:
    return sorted(p.stem for p in robots_dir().glob("*.toml"))


def packaged_environments() -> list[str]:
    return sorted(p.stem for p in environments_dir().glob("*.toml"))


def packaged_sequences() -> dict[str, Path]:
    """Packaged sequences by name (file name without .seq.toml)."""
    folder = environments_dir() / "sequences"
    return {p.name[: -len(".seq.toml")]: p for p in sorted(folder.glob("*.seq.toml"))}


def resolve_sequence_path(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    packaged = packaged_sequences()
    if text in packaged:
        return packaged[text]
    path = Path(text)
    if not path.exists():
        raise SpecError(text, "<file>", f"no such sequence file (packaged: {', '.join(packaged)})")
    return path


def standing_sequence(robot: str, environment: str) -> MotionSequence:
    """A one-segment sequence in which every frame stays put: the start of a new design."""
    segment = Segment(duration=2.0, motion=MappingProxyType({}), free=frozenset(), normals=MappingProxyType({}))
    return MotionSequence(robot=robot, environment=environment, segments=(segment,), seeds=())


@dataclass(frozen=True, eq=False)
class PlanResult:
    """What one re-plan produced: a plan or an error (never both), for sequence `generation`."""

    generation: int
    sequence: MotionSequence
    plan: KinematicPlan | None
    error: PlannerError | None
    message: str

    @property
    def ok(self) -> bool:
        return self.plan is not None

    def violation_frames(self) -> set[str]:
        if isinstance(self.error, InfeasibleError):
            return {v.frame for v in self.error.violations if v.frame}
        if isinstance(self.error, SpecError):
            # SpecError fields name the frame last: "segments[1].motion.LH" or "LH"
            head = self.error.field.rsplit(".", 1)[-1]
            return {head} if head in FRAMES else set()
        return set()

    def violation_segments(self) -> set[int]:
        if isinstance(self.error, InfeasibleError):
            return {v.segment for v in self.error.violations if v.segment is not None}
        if isinstance(self.error, SpecError) and self.error.field.startswith("segments["):
            try:
                return {int(self.error.field[len("segments["):].split("]")[0])}
            except ValueError:
                return set()
        return set()


@dataclass(frozen=True, eq=False)
class SeedPreview:
    """A seed's region grown in the scene (no clearance), or why it cannot be grown."""

    point: np.ndarray
    region: Region | None
    problem: str | None


def describe_timings(plan: KinematicPlan) -> str:
    t = plan.timings_s
    parts = [f"{name} {1e3 * t[name]:.0f} ms" for name in ("iris", "polygonal", "bezier") if name in t]
    return f"plan ok: {', '.join(parts)}; total {1e3 * t.get('total', 0.0):.0f} ms"


class Session:
    """Current scene, robot, sequence and plan, shared by every connected tab."""

    def __init__(self, inputs: Inputs, robot_path=None, debounce_s: float = DEBOUNCE_S):
        self.inputs, self.robot_path = inputs, robot_path
        self.sequence = inputs.sequence
        self.path: Path | None = inputs.sequence.path
        self.planner = KinematicPlanner(inputs.scene, inputs.robot)
        self.generation = 0
        self.result: PlanResult | None = None
        self.seed_previews: dict[int, SeedPreview] = {}
        self.debounce_s = debounce_s
        self.plan_listeners: list[Callable[[PlanResult], None]] = []
        self.seed_listeners: list[Callable[[dict[int, SeedPreview]], None]] = []
        self.input_listeners: list[Callable[[], None]] = []   # robot / scene replaced
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._last_plan_start = 0.0
        self._planned_generation = -1
        self._published = -1
        self._stop = False
        self._seed_cache: dict[tuple, SeedPreview] = {}
        self._thread = threading.Thread(target=self._loop, name="mcplan-replan", daemon=True)
        self._thread.start()

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def open(cls, sequence: str | Path | None = None, robot: str | None = None, env: str | None = None,
             robot_path=None, **kwargs) -> "Session":
        """Load a sequence (name or path), or start a standing sequence for robot/env; `env` alone
        opens the first packaged sequence in that environment, if there is one."""
        if sequence is None and robot is None and env is None:
            sequence = DEFAULT_SEQUENCE
        elif sequence is None and robot is None:
            sequence = next((name for name, path in packaged_sequences().items()
                             if parse_sequence(path).environment == env), None)
        if sequence is not None:
            seq = parse_sequence(resolve_sequence_path(sequence))
            if robot is not None or env is not None:
                seq = replace(seq, robot=robot or seq.robot, environment=env or seq.environment)
        else:
            seq = standing_sequence(robot or "g1", env or "knee_knocker")
        return cls(load_inputs(seq, robot_path), robot_path=robot_path, **kwargs)

    def close(self) -> None:
        with self._wake:
            self._stop = True
            self._wake.notify_all()
        self._thread.join(timeout=5.0)

    # -- edits --------------------------------------------------------------------------------
    def edit(self, sequence: MotionSequence) -> int:
        """Replace the sequence (an edited copy) and schedule a re-plan; returns its generation."""
        with self._wake:
            self.sequence = sequence
            self.generation += 1
            self._wake.notify_all()
            return self.generation

    @property
    def scene(self) -> Scene:
        return self.inputs.scene

    @property
    def robot(self) -> Robot:
        return self.inputs.robot

    def switch_inputs(self, sequence: MotionSequence) -> None:
        """Switch to a sequence whose robot or environment may differ (reloads what changed)."""
        inputs = load_inputs(sequence, self.robot_path, reuse=replace(self.inputs, sequence=self.sequence))
        with self._lock:
            changed = inputs.scene is not self.scene or inputs.robot is not self.robot
            self.inputs = inputs
            if changed:
                self.planner = KinematicPlanner(inputs.scene, inputs.robot)
                self._seed_cache.clear()
            self.path = sequence.path
        if changed:
            for listener in list(self.input_listeners):
                listener()
        self.edit(sequence)

    # -- waiting (tests, bench) ---------------------------------------------------------------
    def wait_for(self, generation: int, timeout: float = 30.0) -> PlanResult:
        """Block until the plan of `generation` (or a newer one) is published and drawn."""
        deadline = time.monotonic() + timeout
        with self._wake:
            while self._published < generation:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f"no plan for generation {generation} within {timeout} s")
                self._wake.wait(remaining)
            return self.result

    # -- the worker ---------------------------------------------------------------------------
    def _loop(self) -> None:
        while True:
            with self._wake:
                while not self._stop and self._planned_generation >= self.generation:
                    self._wake.wait()
                if self._stop:
                    return
                # throttle: at most one plan start per debounce_s (the first edit after a pause goes at once)
                while not self._stop and time.perf_counter() - self._last_plan_start < self.debounce_s:
                    self._wake.wait(self.debounce_s)
                if self._stop:
                    return
                generation, sequence = self.generation, self.sequence
                self._last_plan_start = time.perf_counter()
                planner, scene = self.planner, self.scene
                self._planned_generation = generation
            self._preview_seeds(sequence, scene)
            result = self._plan(planner, generation, sequence)
            with self._wake:
                if generation < self.generation:
                    continue  # a newer edit arrived while planning: it wins
                self.result = result
            for listener in list(self.plan_listeners):
                try:
                    listener(result)
                except Exception:  # a drawing bug must not kill the worker
                    traceback.print_exc()
            with self._wake:
                self._published = max(self._published, generation)
                self._wake.notify_all()

    def _plan(self, planner: KinematicPlanner, generation: int, sequence: MotionSequence) -> PlanResult:
        plan = error = None
        try:
            plan = planner.plan(sequence)
            message = describe_timings(plan)
        except PlannerError as caught:
            error = caught
            message = f"{type(caught).__name__}: {caught}"
        except Exception as caught:  # anything else is a bug, but the GUI must show it
            error = PlannerError(f"{type(caught).__name__}: {caught}")
            message = f"internal error: {type(caught).__name__}: {caught}"
            traceback.print_exc()
        return PlanResult(generation, sequence, plan, error, message)

    def _preview_seeds(self, sequence: MotionSequence, scene: Scene) -> None:
        previews = {}
        for i, seed in enumerate(sequence.seeds):
            key = (id(scene), tuple(np.round(seed.point, 9)))
            preview = self._seed_cache.get(key)
            if preview is None:
                try:
                    preview = SeedPreview(np.asarray(seed.point), grow_region(scene, seed.point, IrisOptions()), None)
                except SpecError as error:
                    preview = SeedPreview(np.asarray(seed.point), None, error.problem)
                self._seed_cache[key] = preview
            previews[i] = preview
        self.seed_previews = previews
        for listener in list(self.seed_listeners):
            try:
                listener(previews)
            except Exception:
                traceback.print_exc()
