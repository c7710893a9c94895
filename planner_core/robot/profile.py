"""Robot profile (`robots/<name>.toml`) → Robot: reads and checks every table, loads the model, locks
joints, adds frames, applies limit overrides and finds the standing pose.

Profile fields (documented in docs/formats.md; robots/*.toml are commented examples):
  model = "example-robot-data:NAME"  or  urdf = "DIR/FILE.urdf" (searched in --robot-path, then
      $MCPLAN_ROBOT_PATH, then the profile's folder), package_dirs = [...] (relative to the URDF's folder)
  collision_from_visual = [link names or patterns]  links whose visual meshes' convex hulls join their
      collision geometry (links without any collision geometry always get them: collision_geometry.py)
  locked_joints = [names or shell patterns]   joints fixed at their standing value
  dynamic_locked_joints = [names or patterns]  joints the dynamic stage alone holds at their standing
      value (DynamicOptions.model.locked_joints): the kinematic stage and the plan keep them
  [extra_frames.NAME] parent = FRAME, xyz = [m], rpy = [rad]   fixed frames added to the model
  [frames] T, LF, RF, LK, RK, LH, RH = model frame names (feet and knees at joint origins)
  [contact_patches.LH] frame, point = [m], normal = [unit]   where a hand's surface touches (frame_map.py)
  [standing] joints = {joint = rad}           the rest take 0; soles and torso are checked level
  [limits] position = {joint = [lo, hi]}, torque = {joint = N·m}, velocity = {joint = rad/s}
  [clearance] one radius (m) per planned frame
  [reach] samples, planes, seed               see planner_core.reach
  [dynamic_weights] NAME = value              this robot's dynamic-stage cost weights (names of
      planner_core.dynamic.options.DynamicWeights; the rest keep their defaults)
  [dynamic_options] GROUP.NAME = value        this robot's other dynamic-stage defaults (DynamicOptions'
      group.field names, e.g. collision.margin, but weights and locked joints, which have the keys above)
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from ..errors import SpecError
from ..frames import FRAMES
from ..geometry import frozen_array
from ..spec import Fields, read_toml
from .collision_geometry import complete_collision
from .frame_map import add_contact_patches, add_extra_frames, knee_foot_lengths, read_frames
from .joints import apply_limit_overrides, joint_selection, lock_joints, read_joint_values
from .model import ReachOptions, Robot
from .model_files import SearchPath, load_model, resolve_profile
from .soles import standing_pose

#: Top-level keys of a robot profile.
PROFILE_KEYS = frozenset({
    "name", "description", "model", "urdf", "package_dirs", "collision_from_visual", "locked_joints", "dynamic_locked_joints", "extra_frames",
    "frames", "contact_patches", "standing", "limits", "clearance", "reach", "dynamic_weights", "dynamic_options",
})
#: Keys of `[standing]` and `[reach]`.
STANDING_KEYS = frozenset({"joints"})
REACH_KEYS = frozenset({"samples", "planes", "seed"})
#: Profile tables that no derived cache depends on: tuning them keeps the reach polytopes.
NOT_DIGESTED = ("dynamic_weights", "dynamic_locked_joints", "dynamic_options")
#: Keys of a `[contact_patches.HAND]` table that no derived cache depends on (where a held face's
#: contact point goes, not the robot's reach).
NOT_DIGESTED_PATCH_KEYS = ("edge_margin",)
#: Clearance radii (m) outside this range are almost certainly a unit mistake.
CLEARANCE_RANGE = (0.0, 0.5)
#: Most reach-polytope samples and half-spaces a profile may ask for (the fit's time grows with both).
MAX_REACH_SAMPLES, MAX_REACH_PLANES = 200_000, 200


def load_robot(name_or_path: str | Path, search_path: SearchPath = None) -> Robot:
    """Load a robot profile (see the module docstring); `search_path` is the CLI's --robot-path."""
    path = resolve_profile(name_or_path)
    root = Fields(read_toml(path), path)
    root.reject_unknown(PROFILE_KEYS)
    name = root.string("name", path.stem, max_length=100)
    root.string("description", "")
    clearance = _read_clearance(root.table_of("clearance"))
    reach = _read_reach(root.table_of("reach", {}))
    model, collision, visual, files = load_model(root, path, search_path)
    collision = complete_collision(root, model, collision, visual)
    standing_fields = root.table_of("standing", {})
    standing_fields.reject_unknown(STANDING_KEYS)
    standing = read_joint_values(standing_fields, "joints", model)
    model, collision, visual = lock_joints(root, model, collision, visual, standing)
    if model.nq - 7 != model.nv - 6:
        raise SpecError(path, "locked_joints", "joints with more than one configuration variable (continuous "
                        "joints) are not supported: lock them")
    add_extra_frames(root, model)
    frames = read_frames(root.table_of("frames"), model)
    frame_ids = {planned: model.getFrameId(name) for planned, name in frames.items()}
    patches = add_contact_patches(root, model, frames, clearance)
    apply_limit_overrides(root.table_of("limits", {}), model)
    q0, soles = standing_pose(standing_fields, model, collision, visual, standing, frame_ids)
    return Robot(
        name=name,
        profile_path=path,
        model_files=files,
        source_digest=source_digest(root.table, files),
        model=model,
        collision_model=collision,
        visual_model=visual,
        frames=MappingProxyType(frames),
        frame_ids=MappingProxyType(frame_ids),
        q0=frozen_array(q0),
        joint_names=tuple(model.names[2:]),
        position_lower=frozen_array(model.lowerPositionLimit[7:]),
        position_upper=frozen_array(model.upperPositionLimit[7:]),
        velocity_limit=frozen_array(model.velocityLimit[6:]),
        torque_limit=frozen_array(model.effortLimit[6:]),
        knee_foot_length=MappingProxyType(knee_foot_lengths(root, model, frame_ids)),
        sole_offset=MappingProxyType({foot: frozen_array(sole.offset) for foot, sole in soles.items()}),
        sole_half_extents=MappingProxyType({foot: frozen_array(sole.half_extents) for foot, sole in soles.items()}),
        clearance=MappingProxyType(clearance),
        reach=reach,
        hand_patches=MappingProxyType(patches),
        dynamic_weights=MappingProxyType(_read_weights(root.table_of("dynamic_weights", {}))),
        dynamic_locked_joints=joint_selection(root, "dynamic_locked_joints", model),
        # names and values are checked where they are used (DynamicOptions.for_robot), as for the weights
        dynamic_options=MappingProxyType(dict(root.table_of("dynamic_options", {}).table)),
    )


def source_digest(profile: Mapping, model_files: tuple[Path, ...]) -> str:
    """SHA-256 of the parsed profile (without its comments, the tables in NOT_DIGESTED and the patch keys
    in NOT_DIGESTED_PATCH_KEYS) and of the model files' bytes."""
    kept = {key: value for key, value in profile.items() if key not in NOT_DIGESTED}
    if isinstance(kept.get("contact_patches"), Mapping):
        kept["contact_patches"] = {hand: ({k: v for k, v in patch.items() if k not in NOT_DIGESTED_PATCH_KEYS}
                                          if isinstance(patch, Mapping) else patch)
                                   for hand, patch in kept["contact_patches"].items()}
    digest = hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode())
    for item in model_files:
        digest.update(Path(item).read_bytes())
    return digest.hexdigest()


def _read_clearance(fields: Fields) -> dict[str, float]:
    fields.reject_unknown(set(FRAMES))
    clearance = {}
    for frame in FRAMES:
        value = fields.number(frame, positive=True)
        if not CLEARANCE_RANGE[0] < value < CLEARANCE_RANGE[1]:
            raise fields.error(frame, f"clearance radius {value} m is outside {CLEARANCE_RANGE} m (a unit mistake?)")
        clearance[frame] = value
    return clearance


def _read_weights(fields: Fields) -> dict[str, float]:
    """Positive weights by name; the names are checked against DynamicWeights where they are used
    (DynamicOptions.for_robot), so that loading a robot does not import the dynamic stage."""
    return {key: fields.number(key, positive=True) for key in fields.table}


def _read_reach(fields: Fields) -> ReachOptions:
    fields.reject_unknown(REACH_KEYS)
    default = ReachOptions()
    return ReachOptions(
        samples=fields.integer("samples", default.samples, minimum=100, maximum=MAX_REACH_SAMPLES),
        planes=fields.integer("planes", default.planes, minimum=4, maximum=MAX_REACH_PLANES),
        seed=fields.integer("seed", default.seed, minimum=0, maximum=2 ** 32 - 1),
    )
