"""The workbench's Simulate job: planner_core.simulate on the current dynamic result, run in a job
worker process (workbench.jobs, `JobRequest.dynamic`), and what it sends back: the verdict and the
simulated robot's configurations at GHOST_RATE_HZ (Pinocchio layout), enough for the ghost that
follows the time slider, with each planned frame's tracking error and each contact frame's force,
measured and planned, at the same times for the plots. No viser here (this runs in the worker).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

#: Configurations per second of simulated time sent back for the ghost.
GHOST_RATE_HZ = 50.0
TARGET = "workbench.simulate_job:simulate_plan"


@dataclass(frozen=True, eq=False)
class SimulatedMotion:
    """A rollout as the workbench shows it: times t (s), configurations q (Pinocchio layout, one row
    per time), whether the robot crossed, when it fell (s, None if it did not), the rollout's status
    ("done", "fell", "cancelled", ...) and its wall time (s); at the times t, per planned frame the
    distance (m) of the simulated frame from the planned one (`tracking`), and per contact frame the
    magnitude (N) of the force measured in MuJoCo and of the planned one (`force`, `planned_force`)."""

    t: np.ndarray
    q: np.ndarray
    crossed: bool
    fell: float | None
    status: str
    wall_seconds: float
    tracking: Mapping[str, np.ndarray] = field(default_factory=lambda: MappingProxyType({}))
    force: Mapping[str, np.ndarray] = field(default_factory=lambda: MappingProxyType({}))
    planned_force: Mapping[str, np.ndarray] = field(default_factory=lambda: MappingProxyType({}))

    def verdict(self) -> str:
        """"crossed", "fell at t = 3.42 s" or "did not cross" (ended upright short of the goal)."""
        if self.crossed:
            return "crossed"
        if self.fell is not None:
            return f"fell at t = {self.fell:.2f} s"
        return "cancelled" if self.status == "cancelled" else "did not cross"

    def to_json_dict(self) -> dict:
        series = {name: {f: np.asarray(v).tolist() for f, v in getattr(self, name).items()} for name in SERIES}
        return {"t": self.t.tolist(), "q": self.q.tolist(), "crossed": self.crossed, "fell": self.fell,
                "status": self.status, "wall_seconds": self.wall_seconds, **series}

    @classmethod
    def from_json_dict(cls, data: dict) -> "SimulatedMotion":
        fell = data.get("fell")
        series = {name: MappingProxyType({f: np.asarray(v, dtype=float) for f, v in data.get(name, {}).items()}) for name in SERIES}
        return cls(t=np.asarray(data["t"], dtype=float), q=np.asarray(data["q"], dtype=float), crossed=bool(data["crossed"]),
                   fell=None if fell is None else float(fell), status=str(data["status"]),
                   wall_seconds=float(data["wall_seconds"]), **series)


#: SimulatedMotion's per-frame series, as named in its JSON.
SERIES = ("tracking", "force", "planned_force")


def ghost_samples(time: np.ndarray, qpos: np.ndarray, to_pinocchio, rate_hz: float = GHOST_RATE_HZ) -> tuple[np.ndarray, np.ndarray]:
    """(t, q): every physics step nearest to a multiple of 1/rate_hz, with q = to_pinocchio(qpos row)."""
    time = np.asarray(time, dtype=float)
    if len(time) == 0:
        return time, np.zeros((0, 0))
    wanted = np.arange(0.0, time[-1] + 1e-9, 1.0 / rate_hz)
    index = np.unique(np.clip(np.searchsorted(time, wanted), 0, len(time) - 1))
    return time[index], np.array([to_pinocchio(qpos[k]) for k in index])


def trace_series(trace, times: np.ndarray) -> dict[str, Mapping[str, np.ndarray]]:
    """SimulatedMotion's `tracking`, `force` and `planned_force` at `times` (s), from a rollout's Trace
    (its per-tick positions and forces, linearly interpolated)."""
    def at(values) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        return np.interp(times, trace.t, values) if len(trace.t) else np.zeros(len(times))

    def norms(by_frame) -> Mapping[str, np.ndarray]:
        return MappingProxyType({f: at(np.linalg.norm(np.asarray(v, dtype=float).reshape(len(trace.t), -1)[:, :3], axis=1))
                                 for f, v in by_frame.items()})

    from planner_core.simulate.summary import tracking_errors

    tracking = {f: at(error) for f, error in tracking_errors(trace).items()}
    return {"tracking": MappingProxyType(tracking), "force": norms(trace.force), "planned_force": norms(trace.planned_force)}


def simulate_plan(dynamic, robot, scene, options, progress, cancel) -> SimulatedMotion:
    """The job target: roll `dynamic` (a DynamicPlan) out in MuJoCo with the default options
    (`options` is unused); progress reports the simulated time as a percentage of the plan's
    (`iteration`) and in seconds (`cost`)."""
    from planner_core.simulate import simulate, summarise
    from planner_core.simulate.state import layout, to_pinocchio

    def report(t, duration):
        progress(int(round(100.0 * t / duration)) if duration > 0 else 0, float(t), float("nan"))

    rollout = simulate(dynamic, robot, scene, None, report, cancel)       # the default SimulateOptions
    summary = summarise(rollout, dynamic, robot, scene)
    where = layout(rollout.sim_model.compile(), rollout.sim_model.joint_names)
    zero = np.zeros(rollout.qvel.shape[1]) if rollout.qvel.ndim == 2 else None
    t, q = ghost_samples(rollout.time, rollout.qpos, lambda row: to_pinocchio(row, zero, where)[0])
    return SimulatedMotion(t=t, q=q, crossed=bool(summary.crossed), fell=rollout.fell, status=str(rollout.status),
                           wall_seconds=float(rollout.wall_seconds), **trace_series(rollout.trace, t))
