"""Robots: a profile (`robots/<name>.toml`, fields in docs/formats.md) loaded into a `Robot`.

  model.py        Robot (Pinocchio model, coal geometry, planned frames, standing pose, limits)
  profile.py      load_robot: reads and checks a profile, builds the Robot
  model_files.py  where profiles and model files are found; loading the model a profile names
  joints.py       joints by name or pattern: standing values, locked joints, limit overrides
  frame_map.py    planned frame → model frame, extra frames, the constant knee–foot length
  soles.py        the standing pose and each foot's sole patch

World frame: metres, z up, x the walking direction. Configurations use Pinocchio's layout (free-flyer
first, quaternion xyzw). Every problem with a profile is a SpecError naming the profile and the field.
"""

from .model import ReachOptions, Robot
from .profile import load_robot

__all__ = ["ReachOptions", "Robot", "load_robot"]
