"""The dynamic stage as a background job in a worker PROCESS (multiprocessing, spawn context).

The GUI process sends the job a plain request (sequence TOML text, robot and environment references,
options); the child loads them itself, plans the kinematic guide, and calls the dynamic function
(`planner_core.dynamic:plan_dynamic` by default) with a progress callback and a multiprocessing
Event as `cancel`. Messages come back through a multiprocessing Queue as tuples:

    ("stage", text) | ("progress", iteration, cost, gap) | ("done", result_dict) | ("error", text)

A poll thread in the GUI process turns them into callbacks. Cancel sets the event (the solver stops
after its current iteration); a process still alive after `CANCEL_GRACE_S` is terminated, then
killed, so a cancel always completes within a second (0.85 s at most). A child that dies without a
message is reported as crashed with its exit code; the server keeps running.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import queue
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

DEFAULT_TARGET = "planner_core.dynamic:plan_dynamic"
CANCEL_GRACE_S = 0.4
POLL_S = 0.05


@dataclass(frozen=True)
class JobRequest:
    """Everything the child needs, as plain picklable data."""

    sequence_toml: str
    folder: str = ""                # informational: the folder the sequence came from (references are absolute)
    robot_path: Any = None
    options: dict | None = None     # DynamicOptions.to_dict() form
    kinematic: bool = True          # plan the kinematic guide in the child (False: pass None)


def resolve_target(target: str) -> Callable:
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def _array(value) -> list:
    return np.asarray(value, dtype=float).tolist()


def result_to_dict(result) -> dict:
    """A DynamicPlan (or anything with its fields) → the plan JSON's "dynamic" part."""
    if isinstance(result, dict):
        return result
    if hasattr(result, "to_json_dict"):
        return result.to_json_dict()
    if hasattr(result, "to_dict"):
        return result.to_dict()
    out: dict[str, Any] = {}
    for key in ("t", "q", "v", "tau"):
        if hasattr(result, key):
            out[key] = _array(getattr(result, key))
    forces = getattr(result, "forces", None)
    if forces is not None:
        out["forces"] = {frame: _array(values) for frame, values in dict(forces).items()}
    contacts = getattr(result, "contacts", None)
    if contacts is not None:
        out["contacts"] = [c if isinstance(c, dict) else dict(vars(c)) for c in contacts]
    report = getattr(result, "report", None)
    if report is not None:
        out["report"] = report if isinstance(report, dict) else {k: v for k, v in vars(report).items() if not k.startswith("_")}
    for key in ("status", "history"):
        if hasattr(result, key):
            value = getattr(result, key)
            out[key] = value if isinstance(value, str) else [list(map(float, h)) for h in value]
    return out


def _child(target: str, request: JobRequest, messages, cancel) -> None:
    """Entry point of the worker process (top level: spawn must import it)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        messages.put(("stage", "loading robot and scene"))
        from planner_core.robot import load_robot
        from planner_core.scene import load_scene
        from planner_core.sequence import parse_sequence

        with tempfile.NamedTemporaryFile("w", suffix=".seq.toml", delete=False) as stream:
            stream.write(request.sequence_toml)
            path = Path(stream.name)
        try:
            sequence = parse_sequence(path)
        finally:
            path.unlink(missing_ok=True)
        scene = load_scene(sequence.environment)
        robot = load_robot(sequence.robot, search_path=request.robot_path)
        kin_plan = None
        if request.kinematic:
            messages.put(("stage", "kinematic guide"))
            from planner_core.kinematic import plan_kinematic

            kin_plan = plan_kinematic(scene, robot, sequence)
        options = None
        if request.options is not None:
            from planner_core.dynamic.options import DynamicOptions

            options = DynamicOptions.from_dict(request.options)
        function = resolve_target(target)
        messages.put(("stage", "dynamic solve"))

        def progress(iteration, cost, gap=float("nan")):
            messages.put(("progress", int(iteration), float(cost), float(gap)))

        result = function(kin_plan, robot, scene, options, progress, cancel)
        messages.put(("done", result_to_dict(result)))
    except BaseException as error:  # everything goes back to the GUI, nothing is swallowed
        messages.put(("error", f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=6)}"))


@dataclass
class JobState:
    status: str = "idle"           # idle | starting | running | done | cancelled | failed
    stage: str = ""
    iteration: int = 0
    cost: float = float("nan")
    history: list = field(default_factory=list)   # (iteration, cost, gap)
    result: dict | None = None
    error: str | None = None
    started_at: float = 0.0
    ended_at: float = 0.0


class DynamicJob:
    """One run of the dynamic stage in a spawned process; `on_change(state)` after every message."""

    def __init__(self, request: JobRequest, on_change: Callable[[JobState], None] | None = None,
                 target: str = DEFAULT_TARGET):
        self.request, self.target = request, target
        self.on_change = on_change
        self.state = JobState()
        context = mp.get_context("spawn")
        self._messages = context.Queue()
        self._cancel = context.Event()
        self._process = context.Process(target=_child, args=(target, request, self._messages, self._cancel),
                                        name="mcplan-dynamic", daemon=True)
        self._poller = threading.Thread(target=self._poll, name="mcplan-dynamic-poll", daemon=True)
        self._finished = threading.Event()
        self._finish_lock = threading.Lock()
        # One thread at a time reaps the child: two concurrent waitpid calls make one of them
        # report a dead process as alive.
        self._process_lock = threading.Lock()

    @property
    def running(self) -> bool:
        return not self._finished.is_set() and self.state.status in ("starting", "running")

    def start(self) -> None:
        self.state.status, self.state.started_at = "starting", time.perf_counter()
        self._process.start()
        self._poller.start()
        self._notify()

    def cancel(self) -> None:
        """Ask the solver to stop; terminate the process if it is still alive after the grace."""
        if self._finished.is_set():
            return
        self._cancel.set()
        with self._process_lock:
            self._process.join(CANCEL_GRACE_S)
            for stop, wait_s in ((self._process.terminate, 0.2), (self._process.kill, 0.25)):
                if not self._process.is_alive():
                    break
                stop()           # SIGTERM first; SIGKILL if the interpreter's teardown still hangs
                self._process.join(wait_s)
        self._finish("cancelled", None)

    def wait(self, timeout: float | None = None) -> JobState:
        self._finished.wait(timeout)
        return self.state

    def _notify(self) -> None:
        if self.on_change is not None:
            try:
                self.on_change(self.state)
            except Exception:
                traceback.print_exc()

    def _finish(self, status: str, error: str | None) -> None:
        with self._finish_lock:
            if self._finished.is_set() or self.state.status in ("done", "cancelled", "failed"):
                return
            self._finish_locked(status, error)

    def _finish_locked(self, status: str, error: str | None) -> None:
        self.state.status, self.state.ended_at = status, time.perf_counter()
        if error is not None:
            self.state.error = error
        self._notify()          # listeners first, so that wait() returns with the GUI updated
        self._finished.set()

    def _handle(self, message) -> None:
        kind = message[0]
        if kind == "stage":
            self.state.stage, self.state.status = message[1], "running"
        elif kind == "progress":
            _, iteration, cost, gap = message
            self.state.iteration, self.state.cost = iteration, cost
            self.state.history.append((iteration, cost, gap))
        elif kind == "done":
            self.state.result = message[1]
            status = "cancelled" if self._cancel.is_set() or message[1].get("status") == "cancelled" else "done"
            self._finish(status, None)
            return
        elif kind == "error":
            self._finish("cancelled" if self._cancel.is_set() else "failed", message[1])
            return
        self._notify()

    def _poll(self) -> None:
        while not self._finished.is_set():
            try:
                message = self._messages.get(timeout=POLL_S)
            except queue.Empty:
                with self._process_lock:
                    alive = self._process.is_alive()
                if not alive and self._messages.empty():
                    code = self._process.exitcode
                    if self._cancel.is_set():
                        self._finish("cancelled", None)
                    else:
                        self._finish("failed", f"the dynamic worker process exited with code {code} without a result")
                continue
            except (EOFError, OSError):
                self._finish("failed", "the dynamic worker's queue closed")
                continue
            self._handle(message)
        with self._process_lock:
            self._process.join(1.0)
            if self._process.is_alive():
                self._process.terminate()
