"""The dynamic stage as a background job in a worker PROCESS (multiprocessing, spawn context).

The GUI process sends the job the plan document it holds (planner_core.plan_io.plan_to_dict of the
session's kinematic plan, robot and environment references made absolute), the model search path
and the options. The child loads the scene, the robot and the kinematic plan from that document
(planner_core.inputs.load_plan: no re-planning) and calls the dynamic function
(`planner_core.dynamic:plan_dynamic` by default), which returns a DynamicPlan, with a progress
callback and a multiprocessing Event as `cancel`. Messages come back through a multiprocessing Queue:

    ("stage", text) | ("progress", iteration, cost, gap) | ("done", DynamicPlan.to_json_dict()) | ("error", text)

and the poll thread in the GUI process turns the result back into a DynamicPlan (JobState.result).
A request with `dynamic` (a DynamicPlan document: the Simulate job, workbench.simulate_job) hands the
target that plan instead of the kinematic one, and the job reads its result back as `result_type`.

A `Worker` can be spawned ahead of its job (`Worker.spawn(target, warm)`): it imports the dynamic
stage and loads the robot and scene of `warm` (a JobRequest of the current plan), then waits for its
request, so that a job started on it begins solving at once. Measured on this machine (bench/workbench.py):
process start and imports, then loading the robot, cost seconds before the solve; a warm worker
moves both before the click. The worker runs at a lower priority (nice +5) so that the GUI process
keeps the cores it needs.
Cancel sets the event (the solver stops after its current iteration); a process still alive after
`CANCEL_GRACE_S` is terminated, then killed, so a cancel always completes within a second (0.85 s at
most). A child that dies without a message (a crash, `kill -9`) is reported with its exit code or
signal; the server keeps running.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
import traceback
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Callable

from planner_core.dynamic.result import DynamicPlan
from planner_core.kinematic import KinematicPlan
from planner_core.plan_io import plan_to_dict
from planner_core.sequence import MotionSequence

from .lifetime import exit_with_parent

DEFAULT_TARGET = "planner_core.dynamic:plan_dynamic"
CANCEL_GRACE_S = 0.4
POLL_S = 0.05


class JobStatus(StrEnum):
    IDLE = "idle"
    STARTING = "starting"
    RUNNING = "running"
    DONE = "done"
    CANCELLED = "cancelled"
    FAILED = "failed"


ACTIVE = (JobStatus.STARTING, JobStatus.RUNNING)
ENDED = (JobStatus.DONE, JobStatus.CANCELLED, JobStatus.FAILED)


@dataclass(frozen=True)
class JobRequest:
    """Everything the child needs, as plain picklable data: `plan` the plan document, `where` names it
    in errors, `robot_path` the model search path, `options` DynamicOptions.to_dict() (None: the
    robot's defaults)."""

    plan: dict
    where: str = "workbench plan"
    robot_path: str | None = None
    options: dict | None = None
    dynamic: dict | None = None     # DynamicPlan.to_json_dict(): the target then gets it instead of the plan

    @classmethod
    def for_plan(cls, plan: KinematicPlan, where: str | Path | None = None, robot_path: str | None = None,
                 options: dict | None = None, dynamic: dict | None = None) -> "JobRequest":
        """The request for `plan`, its sequence's file references made absolute (the child resolves
        them wherever it runs)."""
        document = plan_to_dict(replace(plan, sequence=absolute_references(plan.sequence)))
        return cls(document, str(where or cls.where), robot_path, options, dynamic)


def absolute_references(sequence: MotionSequence) -> MotionSequence:
    """Robot/environment paths made absolute (names stay names)."""
    def fix(reference: str) -> str:
        if reference.endswith(".toml") or "/" in reference:
            return str(Path(reference).resolve())
        return reference

    return replace(sequence, robot=fix(sequence.robot), environment=fix(sequence.environment))


def warm_key(robot: str, environment: str, robot_path: str | None) -> tuple:
    """What a preloaded worker must share with a job to run it: the robot and environment references
    (made absolute as JobRequest.for_plan makes them) and the model search path."""
    sequence = absolute_references(MotionSequence(robot=robot, environment=environment, segments=(), seeds=()))
    return sequence.robot, sequence.environment, robot_path


def resolve_target(target: str) -> Callable:
    """The function `module:name` names."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


WORKER_NICE = 5


def _warm_inputs(warm: JobRequest | None):
    """The robot and scene of `warm`'s plan, loaded ahead of the job (None: nothing to preload)."""
    if warm is None:
        return None
    from pathlib import Path

    from planner_core.inputs import load_inputs
    from planner_core.sequence import sequence_from_table

    return load_inputs(sequence_from_table(warm.plan["sequence"], Path(warm.where)), warm.robot_path)


def _child(target: str, requests, messages, cancel, warm: JobRequest | None, ready) -> None:
    """Entry point of the worker process (top level: spawn must import it): preload, then wait for
    the request and solve it."""
    exit_with_parent()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.nice(WORKER_NICE)
    try:
        from planner_core.dynamic.options import DynamicOptions
        from planner_core.inputs import load_plan

        function = resolve_target(target)
        try:
            reuse = _warm_inputs(warm)
        except Exception:   # a bad preload costs only the time it took: the request loads its own
            reuse = None
        ready.set()
        request = requests.get()
        messages.put(("stage", "loading robot, scene and kinematic plan"))
        loaded = load_plan(request.plan, request.where, request.robot_path, reuse=reuse)
        messages.put(("stage", "dynamic solve" if request.dynamic is None else "simulation"))

        def progress(iteration, cost, gap=float("nan")):
            messages.put(("progress", int(iteration), float(cost), float(gap)))

        if request.dynamic is None:
            options = None if request.options is None else DynamicOptions.from_dict(request.options)
            subject = loaded.plan
        else:      # a job on the dynamic result (the simulation): the target gets that plan, its own options
            options, subject = request.options, DynamicPlan.from_json_dict(request.dynamic)
        result = function(subject, loaded.inputs.robot, loaded.inputs.scene, options, progress, cancel)
        messages.put(("done", result.to_json_dict()))
    except BaseException as error:  # everything goes back to the GUI, nothing is swallowed
        messages.put(("error", f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=6)}"))


def exit_description(code: int | None) -> str:
    """How a process ended, from its exit code (negative: the signal that killed it)."""
    if code is not None and code < 0:
        try:
            return f"was killed by signal {-code} ({signal.Signals(-code).name})"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


@dataclass
class JobState:
    """What the GUI knows of a job; `result` once it is DONE, `error` (first line first) when FAILED."""

    status: JobStatus = JobStatus.IDLE
    stage: str = ""
    iteration: int = 0
    cost: float = float("nan")
    history: list = field(default_factory=list)   # (iteration, cost, gap)
    result: DynamicPlan | None = None
    error: str | None = None
    started_at: float = 0.0
    ended_at: float = 0.0


@dataclass(frozen=True, eq=False)
class Worker:
    """A spawned worker process waiting for one request (see the module docstring)."""

    target: str
    warm: JobRequest | None
    process: object
    requests: object
    messages: object
    cancel: object
    ready: object        # set once the worker has imported and preloaded (bench, tests)

    @classmethod
    def spawn(cls, target: str = DEFAULT_TARGET, warm: JobRequest | None = None) -> "Worker":
        context = mp.get_context("spawn")
        requests, messages, cancel, ready = context.Queue(), context.Queue(), context.Event(), context.Event()
        process = context.Process(target=_child, args=(target, requests, messages, cancel, warm, ready),
                                  name="mcplan-dynamic", daemon=True)
        process.start()
        return cls(target, warm, process, requests, messages, cancel, ready)

    def suits(self, target: str, key: tuple) -> bool:
        """Alive, running `target`, and preloaded with the robot and scene of `key` (warm_key)."""
        return self.process.is_alive() and self.target == target and self.warm is not None and \
            warm_key(self.warm.plan["sequence"]["robot"], self.warm.plan["sequence"]["environment"], self.warm.robot_path) == key

    def stop(self) -> None:
        self.process.terminate()
        self.process.join(1.0)
        if self.process.is_alive():
            self.process.kill()


class DynamicJob:
    """One run of the dynamic stage in a spawned process; `on_change(state)` after every message.
    `worker`: a Worker spawned ahead (Worker.spawn) to run it on; None spawns one at start().
    `result_type`: what the target returns (from_json_dict reads it back; DynamicPlan, or the
    simulation's workbench.simulate_job.SimulatedMotion); its `status` "cancelled" ends the job CANCELLED."""

    def __init__(self, request: JobRequest, on_change: Callable[[JobState], None] | None = None,
                 target: str = DEFAULT_TARGET, worker: Worker | None = None, result_type=DynamicPlan):
        self.request, self.target, self.result_type = request, target, result_type
        self.on_change = on_change
        self.state = JobState()
        self.worker = worker
        self.prewarmed = worker is not None
        self._process = self._messages = self._cancel = None
        self._poller = threading.Thread(target=self._poll, name="mcplan-dynamic-poll", daemon=True)
        self._finished = threading.Event()
        self._finish_lock = threading.Lock()
        # One thread at a time reaps the child: two concurrent waitpid calls make one of them
        # report a dead process as alive.
        self._process_lock = threading.Lock()

    @property
    def running(self) -> bool:
        return not self._finished.is_set() and self.state.status in ACTIVE

    def start(self) -> None:
        self.state.status, self.state.started_at = JobStatus.STARTING, time.perf_counter()
        if self.worker is None:
            self.worker = Worker.spawn(self.target)
        self._process, self._messages, self._cancel = self.worker.process, self.worker.messages, self.worker.cancel
        self.worker.requests.put(self.request)
        self._poller.start()
        self._notify()

    def cancel(self) -> None:
        """Ask the solver to stop; terminate the process if it is still alive after the grace."""
        if self._finished.is_set():
            return
        if self._process is None:      # never started
            self._finish(JobStatus.CANCELLED, None)
            return
        self._cancel.set()
        with self._process_lock:
            self._process.join(CANCEL_GRACE_S)
            for stop, wait_s in ((self._process.terminate, 0.2), (self._process.kill, 0.25)):
                if not self._process.is_alive():
                    break
                stop()           # SIGTERM first; SIGKILL if the interpreter's teardown still hangs
                self._process.join(wait_s)
        self._finish(JobStatus.CANCELLED, None)

    def wait(self, timeout: float | None = None) -> JobState:
        self._finished.wait(timeout)
        return self.state

    def _notify(self) -> None:
        if self.on_change is not None:
            try:
                self.on_change(self.state)
            except Exception:
                traceback.print_exc()

    def _finish(self, status: JobStatus, error: str | None) -> None:
        with self._finish_lock:
            if self._finished.is_set() or self.state.status in ENDED:
                return
            self._finish_locked(status, error)

    def _finish_locked(self, status: JobStatus, error: str | None) -> None:
        self.state.status, self.state.ended_at = status, time.perf_counter()
        if error is not None:
            self.state.error = error
        self._notify()          # listeners first, so that wait() returns with the GUI updated
        self._finished.set()

    def _handle(self, message) -> None:
        kind = message[0]
        if kind == "stage":
            self.state.stage, self.state.status = message[1], JobStatus.RUNNING
        elif kind == "progress":
            _, iteration, cost, gap = message
            self.state.iteration, self.state.cost = iteration, cost
            self.state.history.append((iteration, cost, gap))
        elif kind == "done":
            self._finish_with(message[1])
            return
        elif kind == "error":
            self._finish(JobStatus.CANCELLED if self._cancel.is_set() else JobStatus.FAILED, message[1])
            return
        self._notify()

    def _finish_with(self, document: dict) -> None:
        """The child's result (`result_type.to_json_dict()`) back as a `result_type`."""
        try:
            self.state.result = self.result_type.from_json_dict(document)
        except (KeyError, TypeError, ValueError) as error:
            self._finish(JobStatus.FAILED, f"the dynamic worker's result is malformed: {type(error).__name__}: {error}")
            return
        cancelled = self._cancel.is_set() or self.state.result.status == "cancelled"
        self._finish(JobStatus.CANCELLED if cancelled else JobStatus.DONE, None)

    def _poll(self) -> None:
        while not self._finished.is_set():
            try:
                message = self._messages.get(timeout=POLL_S)
            except queue.Empty:
                with self._process_lock:
                    alive = self._process.is_alive()
                if not alive and self._messages.empty():
                    if self._cancel.is_set():
                        self._finish(JobStatus.CANCELLED, None)
                    else:
                        self._finish(JobStatus.FAILED, f"the dynamic worker process {exit_description(self._process.exitcode)} "
                                                       "without a result")
                continue
            except (EOFError, OSError):
                self._finish(JobStatus.FAILED, "the dynamic worker's queue closed")
                continue
            self._handle(message)
        with self._process_lock:
            self._process.join(1.0)
            if self._process.is_alive():
                self._process.terminate()
