"""Run a sweep on Ray: every point is a task of a PointWorker actor; rows are stored as they finish.

    run = run_sweep(spec, out, workers=2)             # a local Ray with 2 workers
    run = run_sweep(spec, out, address="auto")        # joins a running cluster

Every point's inputs are built and validated before Ray starts. Points already in the folder are
skipped (resume). A worker that dies (killed, out of memory) is replaced and its point re-run once;
a point whose worker dies twice is recorded as an error. When run_sweep starts Ray itself it shuts it
down on the way out, whatever happens; an already initialised Ray (a test's, a notebook's) is used
and left running.
"""

from __future__ import annotations

import collections
import logging
import os
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from ..errors import SpecError
from ..files import atomic_write_text
from .points import PointInputs, build_inputs, design_points, write_inputs
from .results import ResultStore, claim, row_schema
from .spec import SweepSpec
from .stages import SKIPPED, STAGES, StageOutcome
from .worker import PointResult, PointWorker, plan_file, point_row

#: Attempts at a point whose worker process died before it is recorded as an error.
ATTEMPTS = 2


@dataclass(frozen=True)
class SweepRun:
    """What a run did: points in the design, finished before it, run by it; statuses of the last
    stage over the whole folder."""

    out: Path
    points: int
    resumed: int
    ran: int
    workers: int
    threads: int
    statuses: Mapping[str, int]


def sizing(cpus: int, workers: int | None, threads: int | None) -> tuple[int, int]:
    """Workers and threads per worker with workers × threads ≤ cpus (defaults: one worker per CPU)."""
    if workers is not None and workers < 1 or threads is not None and threads < 1:
        raise SpecError("--workers/--threads", "--workers" if workers is not None and workers < 1 else "--threads",
                        "must be at least 1")
    workers = workers or max(1, cpus // (threads or 1))
    threads = threads or max(1, cpus // workers)
    if workers * threads > cpus:
        raise SpecError("--workers/--threads", "--workers", f"{workers} workers × {threads} threads exceed the {cpus} CPUs")
    return workers, threads


@contextmanager
def ray_session(address: str | None, cpus: int):
    """Ray, started here (locally with `cpus` CPUs, or joined at `address`) unless it already is."""
    import ray

    if ray.is_initialized():
        yield ray
        return
    options = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    try:
        if address:
            ray.init(address=address, **options)
        else:
            # the workers import the same planner_core as this process (not another installed copy):
            # Ray's processes inherit PYTHONPATH from this one (a runtime_env would do it too, but
            # through Ray's runtime-env agent, which made every worker start 2-3× slower here).
            # No memory monitor: on a shared machine it kills our workers for others' memory; the
            # kernel's OOM killer still decides, and a killed worker's point is re-run (schedule)
            source = str(Path(__file__).resolve().parents[2])
            with environment(PYTHONPATH=os.pathsep.join(p for p in (source, os.environ.get("PYTHONPATH", "")) if p)):
                ray.init(num_cpus=cpus, _system_config={"memory_monitor_refresh_ms": 0}, **options)
    except ConnectionError as error:
        raise SpecError("--address", "--address", f"cannot join the Ray cluster at {address!r}: {error}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


@contextmanager
def environment(**variables: str):
    """`variables` set in os.environ for the block (for the processes started in it), then restored."""
    before = {name: os.environ.get(name) for name in variables}
    os.environ.update(variables)
    try:
        yield
    finally:
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def run_sweep(spec: SweepSpec, out: str | Path, workers: int | None = None, threads: int | None = None,
              address: str | None = None, robot_path: str | None = None, progress: bool = True) -> SweepRun:
    out = Path(out).resolve()
    environments: dict = {}
    inputs = [build_inputs(spec, point, out, environments) for point in design_points(spec)]
    with claim(out, spec):
        store = ResultStore(out, row_schema(spec))
        done = store.finished()
        todo = [item for item in inputs if item.point.id not in done]
        workers, threads = sizing(os.cpu_count() or 1, workers, threads) if not address else (workers or 0, threads or 1)
        if not todo:
            write_all(inputs)
        else:
            with ray_session(address, workers * threads) as ray:
                if address and not workers:
                    workers = max(1, int(ray.cluster_resources().get("CPU", 1)) // threads)
                pool = WorkerPool(ray, tuple(spec.stages), robot_path, threads, robots_of(todo))
                pool.start(min(workers, len(todo)))
                write_all(inputs)   # while the workers start and load their robots
                schedule(ray, pool, todo, store, out, total=len(inputs), progress=progress)
        rows = store.read()
    last = f"{spec.stages[-1]}.status"
    counts = collections.Counter(rows.column(last).to_pylist())
    return SweepRun(out, len(inputs), len(done), len(todo), workers, threads, MappingProxyType(dict(counts)))


def write_all(inputs: list[PointInputs]) -> None:
    for item in inputs:
        write_inputs(item)


def robots_of(inputs: list[PointInputs]) -> tuple[str, ...]:
    """The robot references of the points' sequences, in order of first use."""
    return tuple(dict.fromkeys(str(tomllib.loads(item.sequence_toml)["robot"]) for item in inputs))


@dataclass
class WorkerPool:
    """PointWorker actors (each with `threads` CPUs) that load `robots` as they start."""

    ray: Any
    stages: tuple[str, ...]
    robot_path: str | None
    threads: int
    robots: tuple[str, ...]
    idle: list = field(default_factory=list)

    def new(self):
        actor = self.ray.remote(num_cpus=self.threads, max_restarts=0)(PointWorker)
        return actor.remote(self.stages, self.robot_path, self.threads, self.robots)

    def start(self, workers: int) -> None:
        self.idle = [self.new() for _ in range(workers)]


def schedule(ray, pool: WorkerPool, todo: list[PointInputs], store: ResultStore, out: Path, total: int,
             progress: bool) -> None:
    """Keep every worker busy with one point at a time; store each batch of finished rows at once,
    after the workers that finished them have their next points (a worker never waits for a write)."""
    from tqdm import tqdm

    stages = pool.stages
    queue = collections.deque(todo)
    attempts: collections.Counter = collections.Counter()
    running = {}

    def submit(worker) -> None:
        if queue:
            item = queue.popleft()
            running[worker.run.remote(item)] = (worker, item)

    for worker in pool.idle:
        submit(worker)
    with tqdm(total=total, initial=total - len(todo), unit="point", disable=not progress, smoothing=0.1) as bar:
        while running:
            ready, pending = ray.wait(list(running), num_returns=1)
            if pending:
                ready += ray.wait(pending, num_returns=len(pending), timeout=0)[0]
            rows, finished = [], []
            for ref in ready:
                worker, item = running.pop(ref)
                try:
                    result = ray.get(ref)
                except (ray.exceptions.RayActorError, ray.exceptions.OutOfMemoryError, ray.exceptions.WorkerCrashedError) as error:
                    attempts[item.point.id] += 1
                    worker = pool.new()
                    if attempts[item.point.id] < ATTEMPTS:
                        queue.appendleft(item)
                        submit(worker)
                        continue
                    result = died(item, stages, error)
                submit(worker)
                finished.append((item, result))
            for item, result in finished:
                if result.plan_json is not None:
                    (out / "plans").mkdir(exist_ok=True)
                    atomic_write_text(out / plan_file(item.point.id), result.plan_json)
                rows.append(result.row)
            store.append(rows)
            bar.update(len(rows))


def died(item: PointInputs, stages, error: Exception) -> PointResult:
    """The row of a point whose worker process died at every attempt."""
    outcomes = {stages[0]: StageOutcome("error", "worker died", f"the worker process died {ATTEMPTS} times on this point: {error}")}
    outcomes.update({stage: StageOutcome(SKIPPED, f"{STAGES[stage].needs} not feasible") for stage in stages[1:]})
    return PointResult(point_row(item.point, outcomes, False, ""), None)
