"""Initial guesses of the dynamic stage.

static: the paper's: every state is the standing pose at rest, every control the torques that hold it
        against gravity with the node's contacts (Crocoddyl's quasiStatic).
ik:     every node's configuration solves the inverse kinematics of the Bézier references at its time
        (planner_core.ik, warm-started from the previous node), its joints inside the bounds of the
        joint-limit barrier and changing by at most the barrier's speed bound × dt from the previous
        node; velocities from finite differences consistent with the symplectic Euler integrator
        (v_{k+1} = (q_{k+1} ⊖ q_k) / dt_k); controls quasi-static at each state. Unbounded, the IK
        guess of the ergoCub crossing moved a shoulder at 25 rad/s and put 19 of its 29 joints on a
        limit, and the limit barrier was 4.2e6 of its cost (measured).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..ik import FrameFollower


def ik_configurations(layout) -> np.ndarray:
    """One configuration per node (len(nodes) × nq) following the references (planner_core.ik),
    within the joint bounds and speeds of the limit barrier (layout.ProblemLayout.joint_bounds)."""
    lower, upper, speed = layout.joint_bounds
    steps = np.array([0.0] + [node.dt if node.kind == "running" else 0.0 for node in layout.nodes[:-1]])
    q0 = layout.x0[:layout.model.nq]
    follower = FrameFollower(layout.robot, layout.model, q0)
    return follower.follow(q0, dict(layout.references), [node.contacts for node in layout.nodes], bounds=(lower, upper),
                           max_change=steps[:, None] * speed[None, :])


def states_from_configurations(dp, configurations: np.ndarray) -> list[np.ndarray]:
    """States (q, v) per node with v from the Euler-consistent finite differences; rest at impulses'
    far side, zero at the start and the end."""
    model = dp.model
    nv = model.nv
    xs = []
    for index, node in enumerate(dp.nodes):
        v = np.zeros(nv)
        if 0 < index < len(dp.nodes) - 1:
            previous = dp.nodes[index - 1]
            if previous.kind == "running" and previous.dt > 0:
                v = pin.difference(model, configurations[index - 1], configurations[index]) / previous.dt
        xs.append(np.concatenate([configurations[index], v]))
    xs[0] = dp.x0.copy()
    xs[-1][model.nq:] = 0.0
    return xs


def static_guess(dp) -> tuple[list[np.ndarray], list[np.ndarray]]:
    xs = [dp.x0.copy() for _ in range(len(dp.nodes))]
    us = list(dp.problem.quasiStatic(xs[:-1]))
    return xs, us


def ik_guess(dp, configurations: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """States from `configurations` (ik_configurations) and quasi-static controls."""
    xs = states_from_configurations(dp, configurations)
    us = list(dp.problem.quasiStatic(xs[:-1]))
    return xs, us
