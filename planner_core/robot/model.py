"""The loaded robot (`Robot`).

World frame: metres, z up, x the walking direction. Configurations use Pinocchio's layout (free-flyer
first, quaternion xyzw).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin

from ..errors import SpecError
from ..frames import FEET
from ..geometry import frozen_array
from ..scene import Start
from ..surfaces import EDGE_MARGIN


@dataclass(frozen=True)
class ReachOptions:
    """How the reach polytopes are fitted (profile `[reach]`): sample count, plane budget, RNG seed."""

    samples: int = 10_000
    planes: int = 30
    seed: int = 0


@dataclass(frozen=True)
class HandPatch:
    """A hand's contact patch: `frame`, the model frame at the touching point of the hand's surface (its
    z axis the outward normal); `depth` (m), how far behind it, along the normal, the planned hand
    frame lies (more than that frame's clearance radius); `edge_margin` (m), how far inside the edges of
    a face it holds the patch's point is placed (surfaces.project_onto_face)."""

    frame: str
    depth: float
    edge_margin: float = EDGE_MARGIN


@dataclass(frozen=True, eq=False)
class Robot:
    """A loaded robot profile. Never mutate `model`; create one `pin.Data` per thread (`create_data`).

    Limits are per actuated dof, in velocity order (`joint_names`, nv - 6 entries): position (rad),
    velocity (rad/s), torque (N·m). `sole_offset[f]` runs from foot frame f to the centre of its sole
    patch (m, world axes of `q0`); `sole_half_extents[f]` are the patch's half length (x) and half width
    (y) in the foot's axes. `clearance[f]` is the radius (m) of the link around planned frame f.
    `hand_patches[h]` is hand h's contact patch (HandPatch; a hand without one touches at its planned
    frame). `source_digest` is the SHA-256 of the parsed profile (not its comments, nor the dynamic stage's keys:
    profile.NOT_DIGESTED) and of the model files as loaded: it keys derived caches.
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
    hand_patches: Mapping[str, HandPatch] = field(default_factory=lambda: MappingProxyType({}))
    dynamic_weights: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    dynamic_locked_joints: tuple[str, ...] = ()
    dynamic_options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    def contact_frame_id(self, frame: str) -> int:
        """The model frame where planned frame `frame` touches: a hand's contact patch, if it has one,
        else the planned frame itself."""
        patch = self.hand_patches.get(frame)
        return self.model.getFrameId(patch.frame) if patch is not None else self.frame_ids[frame]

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
        return frame_positions(self.model, self.create_data() if data is None else data, q, self.frame_ids)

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
            raise SpecError("DynamicOptions", "model.locked_joints",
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
        return random_configurations(self.model, count, rng)


def frame_positions(model: pin.Model, data: pin.Data, q, frame_ids: Mapping[str, int]) -> dict[str, np.ndarray]:
    """World positions (m) of the frames `frame_ids` (name → Pinocchio frame id) at configuration q."""
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    return {frame: pin.updateFramePlacement(model, data, fid).translation.copy() for frame, fid in frame_ids.items()}


def random_configurations(model: pin.Model, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` configurations (count × nq), joints uniform within the model's limits, base at identity."""
    q = np.tile(pin.neutral(model), (count, 1))
    q[:, 7:] = rng.uniform(model.lowerPositionLimit[7:], model.upperPositionLimit[7:], size=(count, model.nq - 7))
    return q
