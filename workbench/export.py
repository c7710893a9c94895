"""Exports: the plan JSON (DESIGN.md "Plan" format) and a self-contained HTML recording of the
animation (viser's scene serializer; the page embeds the scene and opens offline).

The kinematic part comes from planner_core.plan_io.plan_to_dict; the dynamic part is the worker's
result dict (DynamicPlan.to_json_dict()), which crossed the process boundary as plain data.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np

from planner_core.kinematic import KinematicPlan

from .seqfile import sequence_to_toml

PLAN_VERSION = 1


def plan_to_dict(plan: KinematicPlan, dynamic: dict | None = None) -> dict:
    try:
        from planner_core.plan_io import plan_to_dict as core_plan_to_dict
    except ImportError:
        core_plan_to_dict = None
    if core_plan_to_dict is not None:
        document = core_plan_to_dict(plan)
        if dynamic is not None:
            document["dynamic"] = dynamic
        return document
    return {
        "version": PLAN_VERSION,
        "robot": plan.robot,
        "environment": plan.environment,
        "sequence": tomllib.loads(sequence_to_toml(plan.sequence)),
        "regions": [
            {"id": i, "A": np.asarray(r.A).tolist(), "b": np.asarray(r.b).tolist(), "seed": np.asarray(r.seed).tolist()}
            for i, r in enumerate(plan.regions)
        ],
        "kinematic": {
            "frames": {
                frame: [
                    {"t0": p.t0, "t1": p.t1, "region": int(p.region), "control_points": np.asarray(p.control_points).tolist()}
                    for p in trajectory.pieces
                ]
                for frame, trajectory in plan.trajectories.items()
            },
            "timings_s": dict(plan.timings_s),
        },
        **({"dynamic": dynamic} if dynamic is not None else {}),
    }


def plan_json(plan: KinematicPlan, dynamic: dict | None = None) -> bytes:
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
