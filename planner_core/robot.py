"""Robot profile (`robots/<name>.toml`) → Robot: a Pinocchio model with a free-flyer root, its coal
collision and visual geometry, the planned frames, the standing pose, joint limits, sole geometry and
a clearance radius per planned frame.

World frame: metres, z up, x the walking direction. Configurations use Pinocchio's layout (free-flyer
first, quaternion xyzw). Every problem with a profile is a SpecError naming the profile and the field.

Profile fields (see robots/*.toml for commented examples):
  model = "example-robot-data:NAME"  or  urdf = "DIR/FILE.urdf" (searched in --robot-path, then
      $MCPLAN_ROBOT_PATH, then the profile's folder), package_dirs = [...] (relative to the URDF's folder)
  locked_joints = [names or shell patterns]   joints fixed at their standing value
  dynamic_locked_joints = [names or patterns]  joints the dynamic stage alone holds at their standing
      value (DynamicOptions.locked_joints): the kinematic stage and the plan keep them
  [extra_frames.NAME] parent = FRAME, xyz = [m], rpy = [rad]   fixed frames added to the model
  [frames] T, LF, RF, LK, RK, LH, RH = model frame names (feet and knees at joint origins)
  [standing] joints = {joint = rad}           the rest take 0; soles and torso are checked level
  [limits] position = {joint = [lo, hi]}, torque = {joint = N·m}, velocity = {joint = rad/s}
  [clearance] one radius (m) per planned frame
  [reach] samples, planes, seed               see planner_core.reach
  [dynamic_weights] NAME = value              this robot's dynamic-stage cost weights (names of
      planner_core.dynamic.options.DynamicWeights; the rest keep their defaults)
  [dynamic_options] NAME = value              this robot's other dynamic-stage defaults (fields of
      planner_core.dynamic.options.DynamicOptions but weights and locked_joints, which have the keys above)
"""

from __future__ import annotations

import difflib
import fnmatch
import hashlib
import json
import math
import os
from dataclasses import dataclass, field, replace
from functools import cached_property
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin

from .errors import SpecError
from .geometry import frozen_array
from .scene import Start
from .spec import Fields, read_toml

#: Planned frames: torso, feet (ankle joint origins), knees (knee joint origins), hands (palms).
PLANNED_FRAMES = ("T", "LF", "RF", "LK", "RK", "LH", "RH")
FEET = ("LF", "RF")
KNEE_OF = MappingProxyType({"LF": "LK", "RF": "RK"})
#: Colon-separated folders searched for the URDF a profile names (after an explicit search_path).
ROBOT_PATH_ENV = "MCPLAN_ROBOT_PATH"
#: The robot used when none is named (its model ships with example-robot-data).
DEFAULT_ROBOT = "g1"
ERD_PREFIX = "example-robot-data:"
#: Geometry points within this height (m) of a foot's lowest point form its sole patch.
SOLE_PATCH_TOLERANCE = 2e-3
#: Largest height difference (m) allowed between sole corners, and between the two soles, when standing.
FLAT_TOLERANCE = 1e-3
#: Largest tilt (rad) of the torso frame's z axis from vertical in the standing pose.
UPRIGHT_TOLERANCE = 1e-3
#: Knee–foot distance spread (m) over random configurations above which the frame choice is rejected.
CONSTANT_LENGTH_TOLERANCE = 1e-9
#: Plausible ranges of joint limits; URDF placeholders (e.g. 1e9) fall outside and must be overridden.
TORQUE_RANGE = (0.0, 2000.0)  # N·m
VELOCITY_RANGE = (0.0, 100.0)  # rad/s
#: Clearance radii (m) outside this range are almost certainly a unit mistake.
CLEARANCE_RANGE = (0.0, 0.5)


@dataclass(frozen=True)
class ReachOptions:
    """How the reach polytopes are fitted (profile `[reach]`): sample count, plane budget, RNG seed."""

    samples: int = 10_000
    planes: int = 30
    seed: int = 0


@dataclass(frozen=True, eq=False)
class Robot:
    """A loaded robot profile. Never mutate `model`; create one `pin.Data` per thread (`create_data`).

    Limits are per actuated dof, in velocity order (`joint_names`, nv - 6 entries): position (rad),
    velocity (rad/s), torque (N·m). `sole_offset[f]` runs from foot frame f to the centre of its sole
    patch (m, world axes of `q0`); `sole_half_extents[f]` are the patch's half length (x) and half width
    (y) in the foot's axes. `clearance[f]` is the radius (m) of the link around planned frame f.
    `source_digest` is the SHA-256 of the parsed profile (not its comments, nor the dynamic stage's keys:
    _NOT_DIGESTED) and of the model files as loaded: it keys derived caches.
    """

    name: str
    profile_path: Path
    model_files: tuple[Path, ...]
    source_digest: str
    model: pin.Model = field(repr=False)
    collision_model: pin.GeometryModel = field(repr=False)
    visual_model: pin.GeometryModel = field(repr=False)
    frames: Mapping[str, str]
    frame_ids: Mapping[str, int] = field(repr=False)
    q0: np.ndarray = field(repr=False)
    joint_names: tuple[str, ...] = field(repr=False)
    position_lower: np.ndarray = field(repr=False)
    position_upper: np.ndarray = field(repr=False)
    velocity_limit: np.ndarray = field(repr=False)
    torque_limit: np.ndarray = field(repr=False)
    knee_foot_length: Mapping[str, float]
    sole_offset: Mapping[str, np.ndarray]
    sole_half_extents: Mapping[str, np.ndarray]
    clearance: Mapping[str, float]
    reach: ReachOptions
    dynamic_weights: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    dynamic_locked_joints: tuple[str, ...] = ()
    dynamic_options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    def create_data(self) -> pin.Data:
        return self.model.createData()

    @cached_property
    def mass(self) -> float:
        """Total mass (kg)."""
        return float(pin.computeTotalMass(self.model))

    @property
    def ankle_height(self) -> Mapping[str, float]:
        """Height (m) of each foot frame above its sole plane when standing."""
        return MappingProxyType({foot: float(-self.sole_offset[foot][2]) for foot in FEET})

    def frame_positions(self, q, data: pin.Data | None = None) -> dict[str, np.ndarray]:
        """World positions (m) of the planned frames at configuration q."""
        return _frame_positions(self.model, self.create_data() if data is None else data, q, self.frame_ids)

    def standing_configuration(self, start: Start) -> np.ndarray:
        """`q0` with the free-flyer moved to `start.xy` and turned by `start.yaw` about z."""
        q = self.q0.copy()
        q[:2] = start.xy
        q[3:7] = [0.0, 0.0, math.sin(start.yaw / 2.0), math.cos(start.yaw / 2.0)]
        return q

    def standing_frame_positions(self, start: Start) -> dict[str, np.ndarray]:
        return self.frame_positions(self.standing_configuration(start))

    def with_locked_joints(self, names: Sequence[str]) -> "Robot":
        """This robot with the joints `names` fixed at their standing value (q0), by
        pin.buildReducedModel: the same planned frames, geometry, soles and mass, fewer dofs. Limits,
        joint names and q0 keep the order of the joints left."""
        unknown = [name for name in names if name not in self.joint_names]
        if unknown:
            close = difflib.get_close_matches(unknown[0], self.joint_names, n=5, cutoff=0.4)
            raise SpecError("DynamicOptions", "locked_joints",
                            f"{unknown[0]!r} is not a joint of {self.name} (closest: {', '.join(close) or 'none'})")
        locked = set(names)
        keep = np.array([i for i, name in enumerate(self.joint_names) if name not in locked], dtype=int)
        ids = sorted(self.model.getJointId(name) for name in locked)
        model, (collision, visual) = pin.buildReducedModel(self.model, [self.collision_model, self.visual_model], ids,
                                                           np.asarray(self.q0))
        # one configuration variable per joint (checked at loading), so q0's joints follow the dof order
        q0 = np.concatenate([self.q0[:7], self.q0[7:][keep]])
        return replace(
            self, model=model, collision_model=collision, visual_model=visual,
            frame_ids=MappingProxyType({planned: model.getFrameId(name) for planned, name in self.frames.items()}),
            q0=frozen_array(q0), joint_names=tuple(self.joint_names[i] for i in keep),
            position_lower=frozen_array(self.position_lower[keep]), position_upper=frozen_array(self.position_upper[keep]),
            velocity_limit=frozen_array(self.velocity_limit[keep]), torque_limit=frozen_array(self.torque_limit[keep]),
            dynamic_locked_joints=(),
        )

    def random_configurations(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """`count` configurations (count × nq), joints uniform within their limits, base at identity."""
        return _random_configurations(self.model, count, rng)


def _frame_positions(model: pin.Model, data: pin.Data, q, frame_ids: Mapping[str, int]) -> dict[str, np.ndarray]:
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    return {frame: pin.updateFramePlacement(model, data, fid).translation.copy() for frame, fid in frame_ids.items()}


def _random_configurations(model: pin.Model, count: int, rng: np.random.Generator) -> np.ndarray:
    q = np.tile(pin.neutral(model), (count, 1))
    q[:, 7:] = rng.uniform(model.lowerPositionLimit[7:], model.upperPositionLimit[7:], size=(count, model.nq - 7))
    return q


# ----------------------------------------------------------------------------------------------
# Loading


def robots_dir() -> Path:
    return Path(str(resources.files("robots")))


def resolve_profile(name_or_path: str | Path) -> Path:
    """A packaged robot name (`g1`) or a path to a profile TOML file."""
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text or os.sep in text:
        return Path(text)
    path = robots_dir() / f"{text}.toml"
    if not path.exists():
        known = sorted(p.stem for p in robots_dir().glob("*.toml"))
        raise SpecError(text, "robot", f"no packaged robot of that name (known: {', '.join(known)})")
    return path


def model_search_path(search_path: str | Path | Sequence[str | Path] | None = None) -> list[Path]:
    """Folders searched for URDF files: `search_path` (os.pathsep-separated or a list), then $MCPLAN_ROBOT_PATH."""
    entries: list[str] = []
    if isinstance(search_path, (str, Path)):
        entries += str(search_path).split(os.pathsep)
    elif search_path is not None:
        entries += [str(item) for item in search_path]
    entries += os.environ.get(ROBOT_PATH_ENV, "").split(os.pathsep)
    return [Path(os.path.expanduser(entry)) for entry in entries if entry]


def load_robot(name_or_path: str | Path, search_path: str | Path | Sequence[str | Path] | None = None) -> Robot:
    """Load a robot profile (see the module docstring); `search_path` is the CLI's --robot-path."""
    path = resolve_profile(name_or_path)
    root = Fields(read_toml(path), path)
    root.reject_unknown(
        {"name", "description", "model", "urdf", "package_dirs", "locked_joints", "dynamic_locked_joints", "extra_frames",
         "frames", "standing", "limits", "clearance", "reach", "dynamic_weights",
         "dynamic_options"}
    )
    clearance = _read_clearance(root.table_of("clearance"))
    reach = _read_reach(root.table_of("reach", {}))
    model, collision, visual, files = _load_model(root, path, search_path)
    standing = _read_joint_values(root.table_of("standing", {}), "joints", model, allowed={"joints"})
    model, collision, visual = _lock_joints(root, model, collision, visual, standing)
    if model.nq - 7 != model.nv - 6:
        raise SpecError(path, "locked_joints", "joints with more than one configuration variable (continuous "
                        "joints) are not supported: lock them")
    _add_extra_frames(root, model)
    frames = _read_frames(root.table_of("frames"), model)
    frame_ids = {planned: model.getFrameId(name) for planned, name in frames.items()}
    _apply_limit_overrides(root.table_of("limits", {}), model)
    q0, soles = _standing_pose(root, model, collision, visual, standing, frame_ids)
    return Robot(
        name=root.string("name", path.stem),
        profile_path=path,
        model_files=files,
        source_digest=_source_digest(root.table, files),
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
        knee_foot_length=MappingProxyType(_knee_foot_lengths(root, model, frame_ids)),
        sole_offset=MappingProxyType({foot: frozen_array(sole[0]) for foot, sole in soles.items()}),
        sole_half_extents=MappingProxyType({foot: frozen_array(sole[1]) for foot, sole in soles.items()}),
        clearance=MappingProxyType(clearance),
        reach=reach,
        dynamic_weights=MappingProxyType(_read_weights(root.table_of("dynamic_weights", {}))),
        dynamic_locked_joints=_joint_selection(root, "dynamic_locked_joints", model),
        # names and values are checked where they are used (DynamicOptions.for_robot), as for the weights
        dynamic_options=MappingProxyType(dict(root.table_of("dynamic_options", {}).table)),
    )


#: Profile tables that no derived cache depends on: tuning them keeps the reach polytopes.
_NOT_DIGESTED = ("dynamic_weights", "dynamic_locked_joints", "dynamic_options")


def _source_digest(profile: Mapping, model_files: tuple[Path, ...]) -> str:
    """SHA-256 of the parsed profile (without its comments and the tables in _NOT_DIGESTED) and of the
    model files' bytes."""
    kept = {key: value for key, value in profile.items() if key not in _NOT_DIGESTED}
    digest = hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode())
    for item in model_files:
        digest.update(Path(item).read_bytes())
    return digest.hexdigest()


def _load_model(root: Fields, path: Path, search_path) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel, tuple[Path, ...]]:
    """The model named by `model = "example-robot-data:NAME"` or `urdf = "..."` (exactly one)."""
    if root.has("model") == root.has("urdf"):
        raise root.error("model", "give exactly one of `model` (example-robot-data:NAME) or `urdf` (a path)")
    if root.has("model"):
        if root.has("package_dirs"):
            raise root.error("package_dirs", "only used with `urdf`")
        return _load_example_robot_data(root)
    urdf = _find_urdf(root, path, search_path)
    package_dirs = [urdf.parent / item for item in root.string_list("package_dirs", [])] or [urdf.parent]
    try:
        model, collision, visual = pin.buildModelsFromUrdf(
            str(urdf), package_dirs=[str(p) for p in package_dirs], root_joint=pin.JointModelFreeFlyer()
        )
    except (RuntimeError, ValueError) as error:
        raise root.error("urdf", f"Pinocchio cannot load {urdf}: {error}") from None
    return model, collision, visual, (urdf,)


def _load_example_robot_data(root: Fields):
    import example_robot_data

    spec = root.string("model")
    if not spec.startswith(ERD_PREFIX):
        raise root.error("model", f"expected {ERD_PREFIX}NAME, got {spec!r}")
    name = spec[len(ERD_PREFIX):]
    known = sorted(example_robot_data.robots_loader.ROBOTS)
    if name not in known:
        close = difflib.get_close_matches(name, known, n=5)
        raise root.error("model", f"example-robot-data has no robot {name!r} (closest: {', '.join(close) or 'none'})")
    wrapper, _, urdf, srdf = example_robot_data.load_full(name)
    files = tuple(Path(p).resolve() for p in (urdf, srdf) if p)
    return wrapper.model, wrapper.collision_model, wrapper.visual_model, files


def _find_urdf(root: Fields, path: Path, search_path) -> Path:
    text = os.path.expandvars(os.path.expanduser(root.string("urdf")))
    candidate = Path(text)
    if candidate.is_absolute():
        if candidate.is_file():
            return candidate
        raise root.error("urdf", f"model file not found: {candidate}")
    folders = model_search_path(search_path)
    for folder in [*folders, path.parent]:
        if (folder / candidate).is_file():
            return (folder / candidate).resolve()
    searched = ", ".join(str(f) for f in folders) or "empty"
    raise root.error(
        "urdf",
        f"model file {text!r} not found in the model search path ({searched}). This robot's model is not "
        f"shipped with mcplan: put {text} (with its meshes) under a folder, e.g. DIR/{text}, and pass "
        f"--robot-path DIR or set {ROBOT_PATH_ENV}=DIR (folders separated by '{os.pathsep}')",
    )


def _joints_matching(fields: Fields, key: str, pattern: str, model: pin.Model) -> list[str]:
    """Joint names equal to `pattern` or matching it as a shell pattern (fnmatch); at least one."""
    names = list(model.names)[2:]
    matches = [n for n in names if n == pattern] or fnmatch.filter(names, pattern)
    if not matches:
        close = difflib.get_close_matches(pattern, names, n=5, cutoff=0.4)
        raise fields.error(key, f"no joint matches {pattern!r} (closest joint names: {', '.join(close) or 'none'})")
    return matches


def _read_joint_values(fields: Fields, key: str, model: pin.Model, allowed: set[str] | None = None,
                       positive: bool = False) -> dict[str, float]:
    """A table `{joint name or pattern = number}` → {joint name: value}; a joint may match one key only."""
    if allowed is not None:
        fields.reject_unknown(allowed)
    table = fields.table_of(key, {})
    values: dict[str, float] = {}
    for pattern in table.table:
        value = table.number(pattern, positive=positive)
        for joint in _joints_matching(table, pattern, pattern, model):
            if joint in values:
                raise table.error(pattern, f"joint {joint!r} is matched by more than one entry")
            values[joint] = value
    return values


def _joint_selection(root: Fields, key: str, model: pin.Model) -> tuple[str, ...]:
    """The joints that the names or patterns of list `key` match, in model order."""
    matched = {name for pattern in root.string_list(key, []) for name in _joints_matching(root, key, pattern, model)}
    return tuple(name for name in list(model.names)[2:] if name in matched)


def _lock_joints(root: Fields, model, collision, visual, standing: dict[str, float]):
    """Lock `locked_joints` (names or patterns) at their standing value with pin.buildReducedModel."""
    names = _joint_selection(root, "locked_joints", model)
    if not names:
        return model, collision, visual
    locked = sorted(model.getJointId(name) for name in names)
    q_ref = _joint_configuration(model, standing)
    reduced, (collision, visual) = pin.buildReducedModel(model, [collision, visual], locked, q_ref)
    return reduced, collision, visual


def _joint_configuration(model: pin.Model, values: dict[str, float]) -> np.ndarray:
    q = pin.neutral(model)
    for joint, value in values.items():
        if model.existJointName(joint):
            q[model.joints[model.getJointId(joint)].idx_q] = value
    return q


def _add_extra_frames(root: Fields, model: pin.Model) -> None:
    """`[extra_frames.NAME] parent = FRAME, xyz = [...], rpy = [...]`: fixed frames added to the model."""
    table = root.table_of("extra_frames", {})
    for name in table.table:
        fields = table.table_of(name)
        fields.reject_unknown({"parent", "xyz", "rpy"})
        if model.existFrame(name):
            raise table.error(name, f"the model already has a frame named {name!r}")
        parent_id = _frame_id(fields, "parent", fields.string("parent"), model)
        parent = model.frames[parent_id]
        offset = pin.SE3(pin.rpy.rpyToMatrix(fields.vector("rpy", 3, [0.0, 0.0, 0.0])), fields.vector("xyz", 3))
        model.addFrame(pin.Frame(name, parent.parentJoint, parent_id, parent.placement * offset, pin.FrameType.OP_FRAME))


def _frame_id(fields: Fields, key: str, name: str, model: pin.Model) -> int:
    if not model.existFrame(name):
        names = [frame.name for frame in model.frames]
        close = difflib.get_close_matches(name, names, n=5, cutoff=0.4)
        raise fields.error(key, f"the model has no frame {name!r} (closest model frame names: {', '.join(close) or 'none'})")
    return model.getFrameId(name)


def _read_frames(fields: Fields, model: pin.Model) -> dict[str, str]:
    fields.reject_unknown(set(PLANNED_FRAMES))
    frames = {planned: fields.string(planned) for planned in PLANNED_FRAMES}
    for planned, name in frames.items():
        _frame_id(fields, planned, name, model)
    return frames


def _apply_limit_overrides(fields: Fields, model: pin.Model) -> None:
    """`[limits]` overrides written into the model, then a plausibility check of every joint.

    `position = {joint = [lower, upper]}` (rad), `torque = {joint = value}` (N·m), `velocity = {joint =
    value}` (rad/s); keys are joint names or shell patterns (fnmatch).
    """
    fields.reject_unknown({"position", "torque", "velocity"})
    positions = fields.table_of("position", {})
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for pattern in positions.table:
        low, high = positions.vector(pattern, 2)
        if not low < high:
            raise positions.error(pattern, f"lower limit {low} must be below upper limit {high}")
        for joint in _joints_matching(positions, pattern, pattern, model):
            index = model.joints[model.getJointId(joint)].idx_q
            lower[index], upper[index] = low, high
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper
    for key, attribute, (low, high), unit in (
        ("torque", "effortLimit", TORQUE_RANGE, "N·m"),
        ("velocity", "velocityLimit", VELOCITY_RANGE, "rad/s"),
    ):
        limits = getattr(model, attribute).copy()
        for joint, value in _read_joint_values(fields, key, model, positive=True).items():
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


def _read_clearance(fields: Fields) -> dict[str, float]:
    fields.reject_unknown(set(PLANNED_FRAMES))
    clearance = {}
    for frame in PLANNED_FRAMES:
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
    fields.reject_unknown({"samples", "planes", "seed"})
    default = ReachOptions()
    return ReachOptions(
        samples=fields.integer("samples", default.samples, minimum=100),
        planes=fields.integer("planes", default.planes, minimum=4),
        seed=fields.integer("seed", default.seed, minimum=0),
    )


# ----------------------------------------------------------------------------------------------
# Standing pose and soles


def _standing_pose(root: Fields, model, collision, visual, standing: dict[str, float], frame_ids: dict[str, int]):
    """q0 (soles flat on z = 0, torso upright, base over the origin) and each foot's sole patch.

    The sole of a foot is the lowest part of the collision geometry (visual if it has none) of the last
    joint below the foot frame: its points within SOLE_PATCH_TOLERANCE of the lowest one, in the pose
    given by `[standing] joints` with the base at the origin; the sole plane passes through the lowest
    point. The base height then puts the lower sole at z = 0 (the other is within FLAT_TOLERANCE).
    """
    where = root.table_of("standing", {})
    q = _joint_configuration(model, {j: v for j, v in standing.items() if model.existJointName(j)})
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for joint, value in standing.items():
        if model.existJointName(joint):
            index = model.joints[model.getJointId(joint)].idx_q
            if not lower[index] <= value <= upper[index]:
                raise where.error("joints", f"{joint} = {value} is outside its limits [{lower[index]:.4f}, {upper[index]:.4f}] rad")
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    soles = {foot: _sole_patch(where, model, collision, visual, data, frame_ids[foot], foot) for foot in FEET}
    heights = {foot: patch[2] for foot, patch in soles.items()}
    if abs(heights["LF"] - heights["RF"]) > FLAT_TOLERANCE:
        raise where.error("joints", f"the soles are at different heights when standing (LF {heights['LF']:.4f} m, "
                                    f"RF {heights['RF']:.4f} m): make the legs symmetric")
    q[2] = -min(heights.values())  # the lower sole touches z = 0; nothing goes below
    torso_z = data.oMf[frame_ids["T"]].rotation[:, 2]
    tilt = math.acos(min(1.0, float(torso_z[2])))
    if tilt > UPRIGHT_TOLERANCE:
        raise where.error("joints", f"the torso frame is tilted {math.degrees(tilt):.2f} deg from upright when standing")
    return q, {foot: (patch[0], patch[1]) for foot, patch in soles.items()}


def _sole_patch(where: Fields, model, collision, visual, data, frame_id: int, foot: str):
    """(offset foot frame → sole centre in world axes, (half length, half width), sole height z) at `data`."""
    joint_id = _sole_joint(where, model, model.frames[frame_id].parentJoint, foot)
    points = _geometry_points(collision, joint_id)
    if len(points) == 0:
        points = _geometry_points(visual, joint_id)
    if len(points) == 0:
        raise where.error("joints", f"the {foot} foot (joint {model.names[joint_id]}) has no geometry to find its sole")
    placement = data.oMi[joint_id]
    heights = (points @ placement.rotation.T + placement.translation)[:, 2]
    patch = points[heights < heights.min() + SOLE_PATCH_TOLERANCE]
    low, high = patch[:, :2].min(axis=0), patch[:, :2].max(axis=0)
    centre_local = np.array([*(low + high) / 2.0, patch[:, 2].min()])
    half = (high - low) / 2.0
    corners = np.array([[sx, sy, 0.0] for sx in (-1, 1) for sy in (-1, 1)]) * [*half, 0.0] + centre_local
    corner_heights = (corners @ placement.rotation.T + placement.translation)[:, 2]
    if np.ptp(corner_heights) > FLAT_TOLERANCE:
        raise where.error("joints", f"the {foot} sole is not flat when standing: its corners differ by "
                                    f"{1e3 * np.ptp(corner_heights):.1f} mm in height (adjust the ankle angles)")
    centre = placement.act(centre_local)
    offset = centre - data.oMf[frame_id].translation
    return offset, half, float(centre[2])


def _sole_joint(where: Fields, model, joint_id: int, foot: str) -> int:
    """The last joint of the chain below `joint_id` (the body that carries the sole)."""
    while len(model.children[joint_id]) > 0:
        if len(model.children[joint_id]) > 1:
            raise where.error("joints", f"the {foot} frame is not on a single chain to the sole "
                                        f"(joint {model.names[joint_id]} branches)")
        joint_id = model.children[joint_id][0]
    return joint_id


def _geometry_points(geometry: pin.GeometryModel, joint_id: int) -> np.ndarray:
    """Surface points (k×3) of the geometry attached to `joint_id`, in that joint's frame."""
    import coal

    clouds = []
    for item in geometry.geometryObjects:
        if item.parentJoint != joint_id:
            continue
        shape = item.geometry
        if isinstance(shape, coal.Box):
            local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * shape.halfSide
        elif isinstance(shape, coal.Sphere):
            local = np.vstack([np.eye(3), -np.eye(3)]) * shape.radius
        elif isinstance(shape, (coal.Cylinder, coal.Capsule)):
            angles = np.linspace(0.0, 2.0 * np.pi, 32, endpoint=False)
            rim = np.c_[shape.radius * np.cos(angles), shape.radius * np.sin(angles)]
            cap = shape.radius if isinstance(shape, coal.Capsule) else 0.0
            local = np.vstack([np.c_[rim, np.full(32, s * shape.halfLength)] for s in (-1, 1)]
                              + [[[0.0, 0.0, s * (shape.halfLength + cap)]] for s in (-1, 1)])
        elif hasattr(shape, "vertices") and callable(shape.vertices):
            local = np.asarray(shape.vertices(), dtype=float)
        else:
            continue
        clouds.append(local @ item.placement.rotation.T + item.placement.translation)
    return np.vstack(clouds) if clouds else np.zeros((0, 3))


def _knee_foot_lengths(root: Fields, model: pin.Model, frame_ids: dict[str, int], samples: int = 64) -> dict[str, float]:
    """Knee–foot distance of each leg; it must not depend on the configuration (frames at joint origins)."""
    data = model.createData()
    distances = {foot: [] for foot in FEET}
    for q in _random_configurations(model, samples, np.random.default_rng(0)):
        positions = _frame_positions(model, data, q, frame_ids)
        for foot in FEET:
            distances[foot].append(np.linalg.norm(positions[foot] - positions[KNEE_OF[foot]]))
    frames = root.table_of("frames")
    for foot, values in distances.items():
        spread = float(np.ptp(values))
        if spread > CONSTANT_LENGTH_TOLERANCE:
            raise frames.error(
                foot,
                f"the {KNEE_OF[foot]}–{foot} distance varies by {1e3 * spread:.2f} mm over the joint range: map "
                f"{KNEE_OF[foot]} and {foot} to frames at the knee and ankle joint origins (the child links of "
                f"the knee joint and of the first ankle joint)",
            )
    return {foot: float(values[0]) for foot, values in distances.items()}
