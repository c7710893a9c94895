"""The plan as a reference signal: q, v, a and contact wrenches at any time (Pinocchio layout).

Between knots k and k+1 (symplectic Euler, planner_core.dynamic.result): q follows the geodesic from
q[k] to q[k+1], v is interpolated linearly, a = (v[k+1] - v[k]) / dt is constant, and the contact
wrenches are those of knot k (they act with tau[k] over the interval). After the last knot the plan
holds its final state at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pinocchio as pin

from ..dynamic.result import ContactSpan, DynamicPlan


@dataclass(frozen=True, eq=False)
class Sample:
    """The plan at one time: configuration, velocity, acceleration, joint torques (N·m) and each
    frame's contact wrench on the robot (world axes, about the planned frame's origin)."""

    t: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    forces: Mapping[str, np.ndarray]


@dataclass(frozen=True, eq=False)
class Reference:
    plan: DynamicPlan
    model: pin.Model

    @property
    def duration(self) -> float:
        return float(self.plan.t[-1])

    @property
    def contacts(self) -> tuple[ContactSpan, ...]:
        return self.plan.contacts

    def at(self, t: float) -> Sample:
        times = self.plan.t
        plan = self.plan
        if t >= times[-1]:
            zero = np.zeros(self.model.nv)
            return Sample(t, plan.q[-1], zero, zero, plan.tau[-1], {f: w[-1] for f, w in plan.forces.items()})
        k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        dt = times[k + 1] - times[k]
        s = (t - times[k]) / dt
        q = pin.interpolate(self.model, plan.q[k], plan.q[k + 1], s)
        v = (1.0 - s) * plan.v[k] + s * plan.v[k + 1]
        a = (plan.v[k + 1] - plan.v[k]) / dt
        return Sample(t, q, v, a, plan.tau[k], {f: w[k] for f, w in plan.forces.items()})

    def spans_of(self, frame: str) -> tuple[ContactSpan, ...]:
        return tuple(span for span in self.plan.contacts if span.frame == frame)
