"""Where a motion must end: the one rule of the dynamic check `ends_past_obstacles`
(planner_core.motion_metrics.ends_past) and of the simulation's "crossed" verdict (simulate.summary).

With the environment's `[end]` box (Scene.end), the base (free-flyer origin) and both feet's planned
frames must end inside it. Without one, they must end beyond every obstacle whose x extent the torso's
path overlaps: past the largest such x when the torso moved forward (+x), short of the smallest when it
moved back. World frame, metres.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np


def obstacles_beyond(scene, x_start: float, x_end: float) -> float:
    """The x a motion whose torso goes from `x_start` to `x_end` must end beyond: the largest x of the
    obstacles whose x extent overlaps that path (the smallest, moving back); -inf (+inf) if none."""
    low, high = min(x_start, x_end), max(x_start, x_end)
    crossed = [o for o in scene.obstacles if low < o.vertices[:, 0].max() and o.vertices[:, 0].min() < high]
    if x_end >= x_start:
        return max((float(o.vertices[:, 0].max()) for o in crossed), default=-np.inf)
    return min((float(o.vertices[:, 0].min()) for o in crossed), default=np.inf)


def ends_past(scene, torso_x: tuple[float, float], base, feet: Mapping[str, np.ndarray]) -> bool:
    """Whether the base position `base` and the feet positions `feet` (world m, at the motion's end)
    are where the motion must end (module docstring); `torso_x` is the torso's x at the start and end."""
    points = [np.asarray(base, dtype=float)] + [np.asarray(p, dtype=float) for p in feet.values()]
    end = getattr(scene, "end", None)
    if end is not None:
        return all(end.contains(p) for p in points)
    beyond = obstacles_beyond(scene, *torso_x)
    forward = torso_x[1] >= torso_x[0]
    return all((p[0] > beyond) if forward else (p[0] < beyond) for p in points)
