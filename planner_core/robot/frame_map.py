"""A profile's frames: `[extra_frames]` added to the model, `[frames]` mapping each planned frame to a
model frame, and the check that each leg's knee–foot distance is constant (frames at joint origins)."""

from __future__ import annotations

import difflib

import numpy as np
import pinocchio as pin

from ..spec import Fields
from ..frames import FEET, FRAMES, KNEE_OF
from .model import frame_positions, random_configurations

#: Knee–foot distance spread (m) over random configurations above which the frame choice is rejected.
CONSTANT_LENGTH_TOLERANCE = 1e-9
#: Keys of one `[extra_frames.NAME]` table.
EXTRA_FRAME_KEYS = frozenset({"parent", "xyz", "rpy"})


def add_extra_frames(root: Fields, model: pin.Model) -> None:
    """`[extra_frames.NAME] parent = FRAME, xyz = [m], rpy = [rad]`: fixed frames added to the model."""
    table = root.table_of("extra_frames", {})
    for name in table.table:
        fields = table.table_of(name)
        fields.reject_unknown(EXTRA_FRAME_KEYS)
        if model.existFrame(name):
            raise table.error(name, f"the model already has a frame named {name!r}")
        parent_id = frame_id(fields, "parent", fields.string("parent"), model)
        parent = model.frames[parent_id]
        offset = pin.SE3(pin.rpy.rpyToMatrix(fields.vector("rpy", 3, [0.0, 0.0, 0.0])), fields.vector("xyz", 3))
        model.addFrame(pin.Frame(name, parent.parentJoint, parent_id, parent.placement * offset, pin.FrameType.OP_FRAME))


def frame_id(fields: Fields, key: str, name: str, model: pin.Model) -> int:
    """The id of model frame `name`; a SpecError at `key` naming the closest frames if there is none."""
    if not model.existFrame(name):
        names = [frame.name for frame in model.frames]
        close = difflib.get_close_matches(name, names, n=5, cutoff=0.4)
        raise fields.error(key, f"the model has no frame {name!r} (closest model frame names: {', '.join(close) or 'none'})")
    return model.getFrameId(name)


def read_frames(fields: Fields, model: pin.Model) -> dict[str, str]:
    """`[frames]`: planned frame → model frame name, for every planned frame."""
    fields.reject_unknown(set(FRAMES))
    frames = {planned: fields.string(planned) for planned in FRAMES}
    for planned, name in frames.items():
        frame = model.frames[frame_id(fields, planned, name, model)]
        if frame.type == pin.FrameType.JOINT or frame.parentJoint == 0:
            raise fields.error(planned, f"{name!r} is a joint's frame or fixed to the world: map {planned} to a link "
                                        f"(or an [extra_frames] frame) that moves with the robot")
        other = next((p for p, n in frames.items() if n == name and FRAMES.index(p) < FRAMES.index(planned)), None)
        if other is not None:
            raise fields.error(planned, f"{name!r} is also the frame of {other}: every planned frame needs its own")
    return frames


def knee_foot_lengths(root: Fields, model: pin.Model, frame_ids: dict[str, int], samples: int = 64) -> dict[str, float]:
    """Knee–foot distance (m) of each leg; it must not depend on the configuration (frames at joint origins)."""
    data = model.createData()
    distances = {foot: [] for foot in FEET}
    for q in random_configurations(model, samples, np.random.default_rng(0)):
        positions = frame_positions(model, data, q, frame_ids)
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
