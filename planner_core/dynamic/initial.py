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

import math
from dataclasses import replace
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from ..ik import FrameFollower

#: IK weight of a hand's contact patch (a planned hand frame's is planner_core.ik.FRAME_WEIGHTS'; the
#: patch and the frame together set the hand's normal).
PATCH_WEIGHT = 0.3


def ik_configurations(layout) -> np.ndarray:
    """One configuration per node (len(nodes) × nq) following the references (planner_core.ik),
    within the joint bounds and speeds of the limit barrier (layout.ProblemLayout.joint_bounds); a
    hand's contact patch follows its references too (patch_references)."""
    lower, upper, speed = layout.joint_bounds
    steps = np.array([0.0] + [node.dt if node.kind == "running" else 0.0 for node in layout.nodes[:-1]])
    q0 = layout.x0[:layout.model.nq]
    patches = patch_references(layout)
    extra = {f"patch_{hand}": (layout.contact_ids[hand], PATCH_WEIGHT, hand) for hand in patches}
    follower = FrameFollower(layout.robot, layout.model, q0, extra)
    references = {**layout.references, **{f"patch_{hand}": points for hand, points in patches.items()}}
    return follower.follow(q0, references, [node.contacts for node in layout.nodes], bounds=(lower, upper),
                           max_change=steps[:, None] * speed[None, :])


def patch_references(layout) -> dict[str, np.ndarray]:
    """Per hand with a contact patch that holds a surface somewhere in the plan: where its patch
    should be at each node (nodes × 3, m), patch depth below the hand frame's reference along the
    normal of the surface it holds at that node, else of the nearest (in time) one it holds: the
    hand approaches and leaves with its patch towards the surface."""
    out = {}
    for hand, patch in layout.robot.hand_patches.items():
        held = [(node.t, np.asarray(layout.kin.planned.contacts[node.segment][hand].normal, dtype=float))
                for node in layout.nodes if hand in node.contacts]
        if not held:
            continue
        times = np.array([time for time, _ in held])
        normals = np.array([held[int(np.argmin(np.abs(times - node.t)))][1] for node in layout.nodes])
        out[hand] = layout.references[hand] - patch.depth * normals
    return out


def with_patch_rotations(layout, configurations: np.ndarray | None):
    """`layout` with its patch_rotations: at each node where a hand holds with its contact patch, the
    patch frame's rotation in `configurations` (one q per node; the start's where None) turned the
    least way that puts its normal (z) against the held surface's; its spin is the guess's."""
    model = layout.model
    data = model.createData()
    rotations = {}
    for hand in layout.robot.hand_patches:
        held = [k for k, node in enumerate(layout.nodes) if hand in node.contacts]
        if not held:
            continue
        out = np.repeat(np.eye(3)[None], len(layout.nodes), axis=0)
        for k in held:
            q = layout.x0[:model.nq] if configurations is None else configurations[k]
            pin.framesForwardKinematics(model, data, q)
            current = data.oMf[layout.contact_ids[hand]].rotation
            target = -np.asarray(layout.kin.planned.contacts[layout.nodes[k].segment][hand].normal, dtype=float)
            out[k] = turning(current[:, 2], target) @ current
        rotations[hand] = out
    return replace(layout, patch_rotations=MappingProxyType(rotations))


def turning(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least rotation taking unit vector `a` to unit vector `b` (about a ⨯ b; about any axis
    normal to `a` when they are opposite)."""
    axis = np.cross(a, b)
    if np.linalg.norm(axis) < 1e-9:
        if a @ b > 0.0:
            return np.eye(3)
        axis = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
    angle = math.atan2(np.linalg.norm(axis), float(a @ b))
    return pin.exp3(angle * axis / np.linalg.norm(axis))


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
