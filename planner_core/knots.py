"""Configurations between the knots of a dynamic plan, for the checks that must hold along the
motion and not only at the knots (clearance).

With the plan's symplectic Euler, q[k+1] = q[k] ⊕ v[k+1] dt: between two knots the robot moves at the
constant velocity v[k+1], so the configuration at a fraction s of the interval is Pinocchio's
interpolate(q[k], q[k+1], s) exactly.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np
import pinocchio as pin

#: Longest time (s) between two configurations that `along` yields. On the knee-knocker crossings
#: (0.06 s knots) the minimum clearance at 0.01 s is the one at 0.005 s; at 0.02 s G1's was 1.8 mm
#: too high (measured).
SAMPLE_SPACING_S = 0.01


def along(model: pin.Model, t: np.ndarray, q: np.ndarray, spacing: float = SAMPLE_SPACING_S) -> Iterator[tuple[float, np.ndarray]]:
    """(time s, configuration) at every knot and, where knots lie more than `spacing` apart, at evenly
    spaced times between them. Knots at the same time (an impact) get nothing between them."""
    for k in range(len(q)):
        yield float(t[k]), q[k]
        if k + 1 == len(q):
            break
        steps = int(np.ceil((t[k + 1] - t[k]) / spacing - 1e-9))
        for i in range(1, steps):
            yield float(t[k] + (t[k + 1] - t[k]) * i / steps), pin.interpolate(model, q[k], q[k + 1], i / steps)
