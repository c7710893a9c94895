"""Joints named in a profile, by name or shell pattern (fnmatch): standing values, locked joints and
`[limits]` overrides (position rad, torque N·m, velocity rad/s), each checked for plausibility."""

from __future__ import annotations

import difflib
import fnmatch

import numpy as np
import pinocchio as pin

from ..spec import Fields

#: Plausible ranges of joint limits; URDF placeholders (e.g. 1e9) fall outside and must be overridden.
TORQUE_RANGE = (0.0, 2000.0)  # N·m
VELOCITY_RANGE = (0.0, 100.0)  # rad/s
#: Keys of a profile's `[limits]` table.
LIMIT_KEYS = frozenset({"position", "torque", "velocity"})


def joints_matching(fields: Fields, key: str, pattern: str, model: pin.Model) -> list[str]:
    """Joint names equal to `pattern` or matching it as a shell pattern (fnmatch); at least one."""
    names = list(model.names)[2:]
    matches = [n for n in names if n == pattern] or fnmatch.filter(names, pattern)
    if not matches:
        close = difflib.get_close_matches(pattern, names, n=5, cutoff=0.4)
        raise fields.error(key, f"no joint matches {pattern!r} (closest joint names: {', '.join(close) or 'none'})")
    return matches


def read_joint_values(fields: Fields, key: str, model: pin.Model, positive: bool = False) -> dict[str, float]:
    """The table `key` of `fields`, `{joint name or pattern = number}`, as {joint name: value}; a joint
    may match one key only."""
    table = fields.table_of(key, {})
    values: dict[str, float] = {}
    for pattern in table.table:
        value = table.number(pattern, positive=positive)
        for joint in joints_matching(table, pattern, pattern, model):
            if joint in values:
                raise table.error(pattern, f"joint {joint!r} is matched by more than one entry")
            values[joint] = value
    return values


def joint_selection(root: Fields, key: str, model: pin.Model) -> tuple[str, ...]:
    """The joints that the names or patterns of list `key` match, in model order."""
    matched = {name for pattern in root.string_list(key, []) for name in joints_matching(root, key, pattern, model)}
    return tuple(name for name in list(model.names)[2:] if name in matched)


def joint_configuration(model: pin.Model, values: dict[str, float]) -> np.ndarray:
    """The neutral configuration with the joints of `values` (name → rad) set; unknown names are skipped."""
    q = pin.neutral(model)
    for joint, value in values.items():
        if model.existJointName(joint):
            q[model.joints[model.getJointId(joint)].idx_q] = value
    return q


def lock_joints(root: Fields, model: pin.Model, collision: pin.GeometryModel, visual: pin.GeometryModel,
                standing: dict[str, float]) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """Lock `locked_joints` (names or patterns) at their standing value with pin.buildReducedModel."""
    names = joint_selection(root, "locked_joints", model)
    if not names:
        return model, collision, visual
    locked = sorted(model.getJointId(name) for name in names)
    q_ref = joint_configuration(model, standing)
    reduced, (collision, visual) = pin.buildReducedModel(model, [collision, visual], locked, q_ref)
    return reduced, collision, visual


def apply_limit_overrides(fields: Fields, model: pin.Model) -> None:
    """`[limits]` overrides written into the model, then a plausibility check of every joint.

    `position = {joint = [lower, upper]}` (rad), `torque = {joint = value}` (N·m), `velocity = {joint =
    value}` (rad/s); keys are joint names or shell patterns (fnmatch).
    """
    fields.reject_unknown(LIMIT_KEYS)
    _override_positions(fields.table_of("position", {}), model)
    for key, attribute, plausible, unit in (
        ("torque", "effortLimit", TORQUE_RANGE, "N·m"),
        ("velocity", "velocityLimit", VELOCITY_RANGE, "rad/s"),
    ):
        _override_rate_limits(fields, key, attribute, plausible, unit, model)


def _override_positions(positions: Fields, model: pin.Model) -> None:
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for pattern in positions.table:
        low, high = positions.vector(pattern, 2)
        if not low < high:
            raise positions.error(pattern, f"lower limit {low} must be below upper limit {high}")
        for joint in joints_matching(positions, pattern, pattern, model):
            index = model.joints[model.getJointId(joint)].idx_q
            lower[index], upper[index] = low, high
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper


def _override_rate_limits(fields: Fields, key: str, attribute: str, plausible: tuple[float, float], unit: str,
                          model: pin.Model) -> None:
    """Write `[limits].key` into `model.attribute` (per velocity dof), then check every joint's value."""
    low, high = plausible
    limits = getattr(model, attribute).copy()
    for joint, value in read_joint_values(fields, key, model, positive=True).items():
        limits[model.joints[model.getJointId(joint)].idx_v] = value
    setattr(model, attribute, limits)
    # Pinocchio 4 also keeps lower bounds (its URDF parser sets the lower velocity bound to +limit),
    # and buildReducedModel rejects a model whose lower bound exceeds the upper: keep them symmetric
    lower_attribute = "lower" + attribute[0].upper() + attribute[1:]
    if hasattr(model, lower_attribute):
        setattr(model, lower_attribute, -limits)
    for joint_id in range(2, model.njoints):
        value = limits[model.joints[joint_id].idx_v]
        if not low < value < high:
            raise fields.error(
                key,
                f"joint {model.names[joint_id]!r} has {key} limit {value:g} {unit} in the model, outside the "
                f"plausible range ({low:g}, {high:g}); give its real value in [limits].{key}",
            )


def moved_by(model: pin.Model, frame_id: int) -> frozenset[int]:
    """Joints (model indices) whose links move with frame `frame_id`'s link: its parent joint's subtree."""
    return frozenset(model.subtrees[model.frames[frame_id].parentJoint])


def limb_joints(model: pin.Model, frame_id: int, other_frame_id: int) -> frozenset[int]:
    """Joints of the limb that carries frame `frame_id` and not frame `other_frame_id` (a hand's whole
    arm, given the other hand: G1's from the shoulder pitch on)."""
    other = set(model.supports[model.frames[other_frame_id].parentJoint])
    root = next(j for j in model.supports[model.frames[frame_id].parentJoint] if j not in other)
    return frozenset(model.subtrees[root])
