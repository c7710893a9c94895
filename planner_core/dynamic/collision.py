"""The collision barrier of the dynamic stage: a Crocoddyl residual of coal distances, and which
(robot shape, obstacle) pairs get it at which node.

`distance_residual` is one scalar per (robot shape, obstacle) pair of planner_core.collision_shapes:
the signed distance (m). Its Jacobian is -n^T J_p, n the unit normal from the robot's witness point p
to the obstacle and J_p the world-frame linear Jacobian of p moving with its joint. It is compiled
(`_distance.cpp`, built by setup.py): Crocoddyl 3.2.1's Python package has no pair-collision
residual, and the same residual written in Python cost 51 µs per pair against 4.4 µs compiled. It is
only attached to the pairs that can matter: those within collision.activation at a node's
configuration (`pairs_at`), skipping a foot's shapes on an obstacle whose top that foot stands on.
A hand holding an obstacle with its contact patch touches it: its shapes' barrier on that obstacle
acts below HOLD_BOUND instead of the margin (`pair_lower_bounds`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import crocoddyl  # noqa: F401  (loads libcrocoddyl, which _distance links against)
import numpy as np
import pinocchio as pin

from ..frames import FEET, HANDS
from ..robot.joints import limb_joints, moved_by
from ..surfaces import surface_obstacle

try:
    from . import _distance
except ImportError as error:  # an editable checkout that was never built (setup.py compiles it)
    raise ImportError("planner_core.dynamic._distance, the compiled collision residual, is not built: "
                      "run `pip install -e .` in the project folder (it needs a C++17 compiler)") from error

if TYPE_CHECKING:
    from .layout import ProblemLayout


def distance_residual(state, nu: int, shapes, obstacles, pairs, exact_below: float = math.inf, lookback: float = 0.0):
    """The compiled residual (see the module docstring): signed distances (m) of `pairs`, each
    (index into `shapes`, index into `obstacles`); `obstacles` as from obstacle_shapes. A pair whose
    cheap lower bound exceeds `exact_below` (m) takes that bound, with a zero Jacobian row, instead
    of coal's distance: exact for a barrier that acts only below it (its `distances` stay exact).
    With `lookback` h > 0 (s) the distances are those at q ⊕ (-h v) for the state x = (q, v): between
    knots, where q[k] = q[k-1] ⊕ v[k] dt (symplectic Euler), h = s dt is a fraction s back from knot k."""
    return _distance.ShapeDistanceResidual(state, int(nu), [(s.joint, s.placement, s.shape) for s in shapes],
                                           [geometry for _, geometry in obstacles], [tuple(map(int, p)) for p in pairs],
                                           float(exact_below), float(lookback))


#: Lower bound (m) of the barrier between a holding hand's shapes and the obstacle it holds: the patch
#: touches (distance 0), the rest of the hand may not go deeper than this.
HOLD_BOUND = -0.002


def pair_lower_bounds(layout: "ProblemLayout", node, pairs) -> np.ndarray:
    """Per (shape, obstacle) pair, the distance (m) below which its barrier acts at `node`:
    collision.margin; for a hand holding an obstacle with its patch, HOLD_BOUND for the hand's shapes
    and collision.held_margin for the rest of its arm's, on that obstacle."""
    options = layout.options.collision
    bounds = np.full(len(pairs), options.margin)
    model, ids = layout.model, layout.contact_ids
    for hand in HANDS:
        if hand not in node.contacts or hand not in layout.robot.hand_patches:
            continue
        held = surface_obstacle(layout.scene, layout.kin.planned.contacts[node.segment][hand])
        own, arm = moved_by(model, ids[hand]), limb_joints(model, ids[hand], ids["RH" if hand == "LH" else "LH"])
        for index, (shape, obstacle) in enumerate(pairs):
            joint = layout.shapes[shape].joint
            if obstacle == held and joint in arm:
                bounds[index] = HOLD_BOUND if joint in own else min(options.held_margin, options.margin)
    return bounds


def every_pair(layout: "ProblemLayout") -> list[tuple[int, int]]:
    return [(i, j) for i in range(len(layout.shapes)) for j in range(len(layout.obstacles))]


def pairs_at(layout: "ProblemLayout", configurations, within: float | None = None) -> list[list]:
    """Per node, the (shape index, obstacle index) pairs closer than `within` m (default:
    collision.activation) at the given configurations (one q per node), skipping a foot on a surface
    of that obstacle."""
    return pairs_within(layout, pair_distances(layout, configurations), within)


def pairs_within(layout: "ProblemLayout", distances, within: float | None = None) -> list[list]:
    """Per node, the pairs whose distance in `distances` (from pair_distances) is below `within` m
    (default, and at most: collision.activation)."""
    activation = layout.options.collision.activation
    within = activation if within is None else within
    if within > activation:
        raise ValueError("pairs_within: pair_distances is exact only below collision.activation")
    everything = every_pair(layout)
    return [[everything[k] for k in np.flatnonzero(d < within)] if d is not None else [] for d in distances]


def pair_distances(layout: "ProblemLayout", configurations) -> list:
    """Per node, the signed distance (m) of every (shape, obstacle) pair at its configuration (a
    lower bound beyond collision.activation), +inf for a foot's shapes on an obstacle whose top that
    foot stands on (the contact, not a collision); None at impulse and terminal nodes and without
    shapes or configurations."""
    out = [None for _ in layout.nodes]
    if not layout.shapes or configurations is None:
        return out
    everything = every_pair(layout)
    model = layout.model
    probe = distance_residual(layout.state, layout.nu, layout.shapes, layout.obstacles, everything)
    shape_of = np.array([i for i, _ in everything])
    obstacle_of = np.array([j for _, j in everything])
    below = {f: moved_by(model, layout.robot.frame_ids[f]) for f in FEET}   # the foot's own links
    foot_shapes = {f: np.array([s.joint in below[f] for s in layout.shapes]) for f in FEET}
    # a sole resting on an obstacle's top is the contact, not a collision
    resting = {(j, foot): foot_shapes[foot][shape_of] & supports(layout.scene, surface)[obstacle_of]
               for j, contacts in enumerate(layout.kin.planned.contacts) for foot, surface in contacts.items() if foot in FEET}
    data = model.createData()
    for index, node in enumerate(layout.nodes):
        if node.kind != "running":
            continue
        pin.forwardKinematics(model, data, configurations[index])
        # exact below the largest threshold asked of pairs_within (farther pairs get a lower bound)
        distances = np.asarray(probe.distances(data, layout.options.collision.activation))
        for foot in node.contacts:
            if foot in FEET:
                distances[resting[(node.segment, foot)]] = np.inf
        out[index] = distances
    return out


def supports(scene, surface) -> np.ndarray:
    """Per scene obstacle, whether `surface` lies on its top (the obstacle reaches the surface's plane)."""
    level = float(surface.point @ surface.normal) - 1e-3
    return np.array([np.max(obs.vertices @ surface.normal) >= level for obs in scene.obstacles])

