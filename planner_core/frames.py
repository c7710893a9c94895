"""The planned frames, named once for the whole project: torso `T`, feet `LF RF` (ankle joint
origins), knees `LK RK` (knee joint origins) and hands `LH RH` (palms). A robot profile maps each to a
model frame; sequences, plans, reach polytopes and the workbench key everything by these names."""

from __future__ import annotations

from types import MappingProxyType

TORSO = "T"
FEET = ("LF", "RF")
KNEES = ("LK", "RK")
HANDS = ("LH", "RH")
#: Every planned frame, in the order plans and files list them.
FRAMES = (TORSO, "LF", "RF", "LK", "RK", "LH", "RH")
#: The frames with a reach polytope relative to the torso: all but the torso.
REACH_FRAMES = tuple(frame for frame in FRAMES if frame != TORSO)
KNEE_OF = MappingProxyType(dict(zip(FEET, KNEES)))
FOOT_OF = MappingProxyType(dict(zip(KNEES, FEET)))
