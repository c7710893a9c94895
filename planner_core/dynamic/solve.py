"""Running the solver: progress per iteration, cooperative cancellation, a time limit, a relative
stopping test. The solvers are Crocoddyl's SolverBoxFDDP and SolverFDDP with their backward pass
compiled for this CPU and their line search trying two step lengths at a time on two threads
(_riccati.cpp; the same iterates up to rounding).

Crocoddyl calls `_Monitor` (a CallbackAbstract) once per iteration. It reports (iteration, cost,
feasibility gap) to `progress`, and when `cancel()` (or `cancel.is_set()`) turns true, the time limit
has passed, or the iterate is feasible with an expected improvement, or a fall of the cost over the last
`plateau_window` iterations, below `relative_stop` × cost, it
raises `_Stop` out of the solver. The solver's last accepted iterate (xs, us) is kept, and the stage
returns it with status "cancelled", "time_limit" or "converged": a cancelled solve is a normal result
(the workbench can show how far it got), not an error. Anything else thrown by Crocoddyl, and
a non-finite iterate, becomes a SolverError.
"""

from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass, replace
from typing import Callable

import crocoddyl
import numpy as np

from ..errors import SolverError
from . import _riccati   # Crocoddyl's FDDP solvers with the backward pass compiled for this CPU
from .options import SolverOptions
from .result import DynamicStatus

#: Feasibility gap (Crocoddyl's ffeas) below which an iterate counts as dynamically feasible.
FEASIBLE_GAP = 1e-9

#: progress(iteration, cost, gap): called after every iteration.
Progress = Callable[[int, float, float], None]


def set_openmp_threads(count: int) -> bool:
    """Set the OpenMP thread count of the calling thread (Eigen's products inside Crocoddyl and
    Pinocchio use OpenMP here). With the default (one per core) and a busy 2-core machine, one
    backward pass of a 113-knot G1 problem took 0.2-13 s instead of 0.03 s (measured). Returns False
    when libgomp cannot be found (then OMP_NUM_THREADS must be set before the process starts)."""
    global _gomp
    try:
        if _gomp is None:
            _gomp = ctypes.CDLL("libgomp.so.1")
        _gomp.omp_set_num_threads(int(count))
        return True
    except OSError:
        return False


_gomp = None


class _Stop(Exception):
    def __init__(self, reason: DynamicStatus):
        super().__init__(reason)
        self.reason = reason


def is_cancelled(cancel) -> bool:
    if cancel is None:
        return False
    if hasattr(cancel, "is_set"):
        return bool(cancel.is_set())
    return bool(cancel())


class _Monitor(crocoddyl.CallbackAbstract):
    def __init__(self, progress: Progress | None, cancel, deadline: float, offset: int = 0, relative_stop: float = 0.0,
                 window: int = 0):
        crocoddyl.CallbackAbstract.__init__(self)
        self.progress, self.cancel, self.deadline, self.offset = progress, cancel, deadline, offset
        self.relative_stop, self.window = relative_stop, window
        self.history: list[tuple[int, float, float]] = []
        self.snapshot = None

    def __call__(self, solver):
        entry = (self.offset + int(solver.iter) + 1, float(solver.cost), float(solver.ffeas))
        self.history.append(entry)
        self.snapshot = ([x.copy() for x in solver.xs], [u.copy() for u in solver.us])
        if self.progress is not None:
            self.progress(*entry)
        if is_cancelled(self.cancel):
            raise _Stop(DynamicStatus.CANCELLED)
        if entry[2] <= FEASIBLE_GAP and self._stationary(float(solver.stop)):
            raise _Stop(DynamicStatus.CONVERGED)
        if time.perf_counter() > self.deadline:
            raise _Stop(DynamicStatus.TIME_LIMIT)

    def _stationary(self, expected: float) -> bool:
        """At a feasible iterate: the expected improvement, or the cost's fall over the last `window`
        iterations (from a feasible iterate too), is below relative_stop × cost."""
        cost = self.history[-1][1]
        tolerance = self.relative_stop * abs(cost)
        if expected < tolerance:
            return True
        if self.window and len(self.history) > self.window:
            earlier = self.history[-1 - self.window]
            return earlier[2] <= FEASIBLE_GAP and earlier[1] - cost < tolerance
        return False


@dataclass(frozen=True, eq=False)
class SolveOutcome:
    status: DynamicStatus
    xs: list
    us: list
    iterations: int
    cost: float
    gap: float
    history: tuple
    seconds: float
    warmup: int = 0      # of the iterations, those of the warm-up (run_warmup)

    def then(self, more: "SolveOutcome") -> "SolveOutcome":
        """This solve continued by `more` (which started from its iterate)."""
        return SolveOutcome(more.status, more.xs, more.us, self.iterations + more.iterations, more.cost, more.gap,
                            self.history + more.history, self.seconds + more.seconds, self.warmup + more.warmup)


def solver_of(dp):
    """The solver of `dp.problem`, made on first use and kept with it: its line search's second set of
    action datas (_riccati.cpp) then lasts from the warm-up through the collision rounds, and is remade
    only for the nodes that a round rebuilds."""
    if dp.fddp is None:
        dp.fddp = _riccati.SolverBoxFDDP(dp.problem) if dp.solver == "boxfddp" else _riccati.SolverFDDP(dp.problem)
    return dp.fddp


def step_lengths(largest: float) -> list[float]:
    """The line search's step lengths: Crocoddyl's (1, 1/2, ..., 2^-9) from `largest` down. The
    search accepts the first that passes, so dropping steps that never pass leaves every iterate as
    it was and saves their rollouts (a pair of them on two threads, _riccati.cpp)."""
    return [2.0 ** -i for i in range(10) if 2.0 ** -i <= largest]


def run_solver(dp, xs0, us0, options: SolverOptions, progress: Progress | None = None, cancel=None,
               deadline: float | None = None, offset: int = 0) -> SolveOutcome:
    """Solve `dp.problem` with the solver it was built for, from (xs0, us0), within
    options.max_iterations and the deadline."""
    start = time.perf_counter()
    deadline = start + options.time_limit_s if deadline is None else deadline
    solver = solver_of(dp)
    if dp.solver == "boxfddp":
        # the box QP of every node is infeasible when the guess itself lies outside the torque box
        us0 = [np.clip(u, m.u_lb, m.u_ub) if len(u) else u for u, m in zip(us0, dp.problem.runningModels)]
    solver.th_stop = options.stop_threshold
    solver.set_step_lengths(step_lengths(options.largest_step))
    solver.reg_incFactor = options.regularisation_growth
    monitor = _Monitor(progress, cancel, deadline, offset, options.relative_stop, options.plateau_window)
    solver.setCallbacks([monitor])
    status = None
    if is_cancelled(cancel):
        return SolveOutcome(DynamicStatus.CANCELLED, list(xs0), list(us0), 0, float("nan"), float("nan"), (), 0.0)
    try:
        converged = solver.solve(list(xs0), list(us0), int(options.max_iterations), False, 1e-9)
        # Crocoddyl's solve returns False both at the iteration budget and when the regularisation
        # reaches its maximum (no descent direction found): the latter is a stall
        status = (DynamicStatus.CONVERGED if converged else DynamicStatus.MAX_ITERATIONS
                  if solver.iter + 1 >= options.max_iterations else DynamicStatus.STALLED)
        xs, us = [x.copy() for x in solver.xs], [u.copy() for u in solver.us]
        cost, gap = float(solver.cost), float(solver.ffeas)
    except _Stop as stop:
        status = stop.reason
        xs, us = monitor.snapshot if monitor.snapshot is not None else (list(xs0), list(us0))
        cost = monitor.history[-1][1] if monitor.history else float("nan")
        gap = monitor.history[-1][2] if monitor.history else float("nan")
    except (RuntimeError, ValueError, ArithmeticError) as error:
        raise SolverError("dynamic", type(solver).__name__, f"crashed: {error}") from None
    if not all(np.all(np.isfinite(x)) for x in xs) or not all(np.all(np.isfinite(u)) for u in us):
        raise SolverError("dynamic", type(solver).__name__, f"non-finite iterate ({status})")
    iterations = len(monitor.history)
    return SolveOutcome(status, xs, us, iterations, cost, gap, tuple(monitor.history), time.perf_counter() - start)


def run_warmup(dp, xs0, us0, options: SolverOptions, progress: Progress | None = None, cancel=None, deadline: float | None = None,
               offset: int = 0) -> SolveOutcome:
    """The warm-up (SolverOptions.warmup_scale): `run_solver` with the contact barriers scaled down,
    until feasible and stationary by the relative stop at warmup_relative_stop. The weights are the
    built ones again afterwards, and the outcome's cost is the full problem's at its iterate."""
    dp.scale_contact_costs(options.warmup_scale)
    try:
        warm = run_solver(dp, xs0, us0, replace(options, relative_stop=options.warmup_relative_stop), progress, cancel,
                          deadline, offset)
    finally:
        dp.scale_contact_costs(1.0)
    return replace(warm, cost=float(dp.problem.calc(warm.xs, warm.us)), warmup=warm.iterations)
