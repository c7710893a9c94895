"""The shooting nodes of the dynamic stage, in time order.

Segment j has N_j running knots of dt_j = duration_j / N_j with the contacts of `planned.contacts[j]`.
Where a contact is made (a frame in contact in segment j+1 but not in j) an impulse node with all
contacts of segment j+1 comes first. A terminal node holds the last segment's contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import SpecError
from ..frames import FRAMES
from .options import DynamicOptions


@dataclass(frozen=True)
class Node:
    """One shooting node: kind 'running' | 'impulse' | 'terminal', its segment, time t (s), step dt (s),
    and the planned frames in contact."""

    kind: str
    segment: int
    t: float
    dt: float
    contacts: tuple[str, ...]


def knots_per_segment(kin_plan, options: DynamicOptions) -> tuple[int, ...]:
    segments = kin_plan.sequence.segments
    knots = options.discretisation.knots
    if knots is not None:
        if len(knots) != len(segments):
            raise SpecError("DynamicOptions", "discretisation.knots", f"{len(knots)} knot counts for {len(segments)} segments")
        return tuple(int(k) for k in knots)
    return tuple(max(2, int(math.ceil(s.duration / options.discretisation.dt - 1e-9))) for s in segments)


def build_nodes(kin_plan, options: DynamicOptions) -> tuple[Node, ...]:
    times = kin_plan.sequence.times
    planned = kin_plan.planned
    nodes = []
    counts = knots_per_segment(kin_plan, options)
    for j, count in enumerate(counts):
        contacts = tuple(f for f in FRAMES if f in planned.contacts[j])
        if j > 0:
            previous = set(planned.contacts[j - 1])
            if set(contacts) - previous:
                nodes.append(Node("impulse", j, float(times[j]), 0.0, contacts))
        dt = (times[j + 1] - times[j]) / count
        if contacts:
            check_contact_gains(options, dt, j)
        for k in range(count):
            nodes.append(Node("running", j, float(times[j] + k * dt), float(dt), contacts))
    last = len(counts) - 1
    nodes.append(Node("terminal", last, float(times[-1]), 0.0, tuple(f for f in FRAMES if f in planned.contacts[last])))
    return tuple(nodes)


def check_contact_gains(options: DynamicOptions, dt: float, segment: int) -> None:
    """Raise SpecError unless the Baumgarte contact gains are stable at knot spacing `dt` (s).

    Under the symplectic Euler step the contact error e and its rate v follow
    v' = (1 - kd dt) v - kp dt e, e' = e + dt v': stable iff kd dt < 2 and kp dt² < 4 - 2 kd dt.
    Beyond that FDDP stalls at once (measured at dt 0.08 s with the default gains)."""
    kd, kp = options.contacts.damping, options.contacts.stiffness
    if kd * dt < 2.0 and kp * dt**2 < 4.0 - 2.0 * kd * dt:
        return
    field = "contacts.damping" if kd * dt >= 2.0 else "contacts.stiffness"
    raise SpecError("DynamicOptions", field,
                    f"segment {segment + 1}: knots {dt:.3f} s apart with contacts.damping {kd:g} /s and contacts.stiffness "
                    f"{kp:g} /s² make the discretised contacts unstable (needs kd·dt < 2 and kp·dt² < 4 - 2 kd·dt): "
                    "use more knots or lower gains")
