"""A profile's frames: `[extra_frames]` added to the model, `[frames]` mapping each planned frame to a
model frame, `[contact_patches]` (each hand's contact point on its surface), and the check that each
leg's knee–foot distance is constant (frames at joint origins)."""

from __future__ import annotations

import difflib

import numpy as np
import pinocchio as pin

from ..spec import Fields
from ..surfaces import EDGE_MARGIN, plane_axes
from ..frames import FEET, FRAMES, HANDS, KNEE_OF
from .model import HandPatch, frame_positions, random_configurations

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


#: Keys of one `[contact_patches.HAND]` table.
PATCH_KEYS = frozenset({"frame", "point", "normal", "edge_margin"})
#: Name of the frame added at each hand's contact patch (z axis: the patch's outward normal).
PATCH_FRAME = "mcplan_patch_{}"
#: How far (m) the planned hand frame may lie off its patch's normal line.
PATCH_AXIS_TOLERANCE = 1e-3


def add_contact_patches(root: Fields, model: pin.Model, frames: dict[str, str],
                        clearance: dict[str, float]) -> dict[str, HandPatch]:
    """`[contact_patches.LH] frame = FRAME, point = [m], normal = [unit], edge_margin = m (optional)`: the
    point of a hand's real surface that touches (in FRAME's coordinates), its outward normal, and how far
    from a held face's edges that point is placed (default surfaces.EDGE_MARGIN). A frame PATCH_FRAME is added
    there (z axis = the normal). The planned hand frame must lie on the normal line behind the patch,
    deeper than its clearance radius: standing at its clearance from a surface, the patch touches it."""
    table = root.table_of("contact_patches", {})
    table.reject_unknown(set(HANDS))
    patches = {}
    for hand in table.table:
        fields = table.table_of(hand)
        fields.reject_unknown(PATCH_KEYS)
        parent_id = frame_id(fields, "frame", fields.string("frame"), model)
        normal = fields.vector("normal", 3)
        if not np.isclose(np.linalg.norm(normal), 1.0, atol=1e-6):
            raise fields.error("normal", f"must be a unit vector (its norm is {np.linalg.norm(normal):.6f})")
        parent = model.frames[parent_id]
        local = pin.SE3(rotation_with_z(normal), fields.vector("point", 3))
        placement = parent.placement * local
        model.addFrame(pin.Frame(PATCH_FRAME.format(hand), parent.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME))
        planned = placement.actInv(model.frames[model.getFrameId(frames[hand])].placement.translation)
        depth = -float(planned[2])
        if np.linalg.norm(planned[:2]) > PATCH_AXIS_TOLERANCE or depth <= clearance[hand]:
            raise fields.error("point", f"the planned frame {frames[hand]!r} is at {np.round(planned, 4).tolist()} m in the "
                                        f"patch frame (z = normal): it must lie on the patch's normal line (within "
                                        f"{1e3 * PATCH_AXIS_TOLERANCE:g} mm) deeper than its clearance {clearance[hand]} m")
        margin = fields.number("edge_margin", EDGE_MARGIN, within=(0.0, 0.1))
        patches[hand] = HandPatch(PATCH_FRAME.format(hand), depth, margin)
    return patches


def rotation_with_z(normal: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is the unit vector `normal`."""
    return np.column_stack([*plane_axes(normal), normal])
