"""Exports: the plan JSON (planner_core.plan_io's format, docs/formats.md) and a self-contained HTML
recording of the animation (viser's scene serializer; the page embeds the scene and opens offline)."""

from __future__ import annotations

import json

import numpy as np

from planner_core.dynamic.result import DynamicPlan
from planner_core.kinematic import KinematicPlan
from planner_core.plan_io import plan_to_dict


def plan_json(plan: KinematicPlan, dynamic: DynamicPlan | None = None) -> bytes:
    """The plan document of `plan` (with the dynamic result, if any) as indented JSON."""
    return json.dumps(plan_to_dict(plan, dynamic), indent=1).encode("utf-8")


def record_html(server, duration: float, show_time, fps: float = 20.0) -> str:
    """Replay [0, duration] through `show_time(t)` while viser's serializer records, and return
    the standalone HTML page (the live tabs see the same replay)."""
    serializer = server.get_scene_serializer()
    steps = max(2, int(duration * fps) + 1)
    for t in np.linspace(0.0, duration, steps):
        show_time(float(t))
        serializer.insert_sleep(1.0 / fps)
    return serializer.as_html()
