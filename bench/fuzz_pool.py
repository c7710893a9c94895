"""A small process pool for the fuzz bench: one input at a time per worker, each timed inside its worker.

A worker sets itself up (imports, cached models) before it says it is ready, and then times every
input it handles itself: wall seconds (`seconds`) and its own CPU seconds (`cpu_s`), from the moment
it has the input to the moment the outcome is ready — neither the pool's start-up, a replacement
worker's start-up nor the parent's polling is counted. The parent never blocks on one worker: a
worker that is still starting is polled like a busy one. A worker that has not answered `kill_after_s`
wall seconds after it got its input is killed (outcome "hang", with the wall seconds it had); a
worker that dies is an outcome "crash" with its exit code. Either way a fresh worker takes its place.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

#: One BLAS / OpenMP thread per worker: workers x threads stays within the cores.
ONE_THREAD = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def serve(connection, setup: Callable[[], object], handle: Callable[[dict, object], dict]) -> None:
    """Worker side: `state = setup()`, then `handle(item, state)` for every item until None."""
    state = setup()
    connection.send("ready")
    while (item := connection.recv()) is not None:
        wall, cpu = time.perf_counter(), time.process_time()
        outcome = handle(item, state)
        outcome.update(seconds=time.perf_counter() - wall, cpu_s=time.process_time() - cpu)
        connection.send(outcome)


@dataclass
class Slot:
    """One worker process and the input it holds (None: idle or starting)."""

    context: object
    target: Callable
    connection: object = None
    process: object = None
    ready: bool = False
    item: int | None = None
    given_at: float = 0.0

    def start(self) -> None:
        self.connection, child = self.context.Pipe()
        self.process = self.context.Process(target=self.target, args=(child,), daemon=True)
        self.process.start()
        child.close()
        self.ready, self.item = False, None

    def give(self, index: int, item: dict) -> None:
        self.item, self.given_at = index, time.perf_counter()
        self.connection.send(item)

    def poll(self, kill_after_s: float) -> dict | None:
        """The held input's outcome once there is one; marks the worker ready when it says so."""
        if self.connection.poll(0):
            try:
                message = self.connection.recv()
            except EOFError:
                return self.died()
            if message == "ready":
                self.ready = True
                return None
            return message
        if not self.process.is_alive():
            return self.died()
        if self.item is not None and time.perf_counter() - self.given_at > kill_after_s:
            self.process.kill()
            return {"result": "hang", "seconds": time.perf_counter() - self.given_at, "killed": True}
        return None

    def died(self) -> dict:
        self.process.join(5)
        return {"result": "crash", "error": f"exit code {self.process.exitcode}"}


def run_pool(items: list[dict], target: Callable, workers: int, kill_after_s: float,
             budget_s: float = float("inf")) -> list[dict | None]:
    """Every item's outcome, in order (None for those not started within `budget_s` seconds)."""
    os.environ.update(ONE_THREAD)   # inherited by the spawned workers
    context = mp.get_context("spawn")
    slots = [Slot(context, target) for _ in range(min(workers, len(items)))]
    for slot in slots:
        slot.start()
    results: list[dict | None] = [None] * len(items)
    queue, deadline, done = list(range(len(items)))[::-1], time.perf_counter() + budget_s, 0
    while any(slot.item is not None for slot in slots) or (queue and time.perf_counter() < deadline):
        for slot in slots:
            outcome = slot.poll(kill_after_s)
            if outcome is not None and slot.item is not None:
                results[slot.item], done = outcome, done + 1
                if outcome["result"] in ("hang", "crash"):
                    slot.start()
                slot.item = None
                if done % 100 == 0:
                    print(f"  {done}/{len(items)}", file=sys.stderr, flush=True)
            elif outcome is not None:
                raise RuntimeError(f"a fuzz worker died while starting: {outcome['error']}")
            if slot.ready and slot.item is None and queue and time.perf_counter() < deadline:
                index = queue.pop()
                slot.give(index, items[index])
        time.sleep(0.01)
    for slot in slots:
        if slot.process.is_alive():
            slot.connection.send(None)
            slot.process.join(10)
    return results
