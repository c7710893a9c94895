"""TEST DOUBLES of planner_core.dynamic.plan_dynamic for the workbench's job machinery (never used by
the product). Same call signature: (kin_plan, robot, scene, options, progress, cancel)."""

from __future__ import annotations

import time

import numpy as np


def slow_plan(kin_plan, robot, scene, options, progress, cancel):
    """Reports 1 iteration every 50 ms for up to 60 s; honours cancel between iterations."""
    for iteration in range(1, 1200):
        if cancel.is_set():
            return {"status": "cancelled"}
        progress(iteration, 1.0 / iteration, 0.0)
        time.sleep(0.05)
    return {"status": "max_iterations"}


def quick_plan(kin_plan, robot, scene, options, progress, cancel):
    """Five iterations, then a result in the plan JSON's "dynamic" form (standing robot)."""
    q0 = robot.standing_configuration(scene.start)
    t = np.linspace(0.0, kin_plan.duration if kin_plan is not None else 1.0, 11)
    nu = robot.model.nv - 6
    for iteration in range(1, 6):
        progress(iteration, 10.0 / iteration, 0.0)
    return {
        "t": t.tolist(), "q": [q0.tolist()] * len(t), "tau": (0.2 * np.ones((len(t), nu)) * robot.torque_limit).tolist(),
        "forces": {"LF": [[0.0, 0.0, 150.0, 0, 0, 0]] * len(t), "RF": [[5.0, 0.0, 150.0, 0, 0, 0]] * len(t)},
        "report": {"iterations": 5, "cost": 2.0}, "status": "converged",
    }


def crashing_plan(kin_plan, robot, scene, options, progress, cancel):
    progress(1, 1.0, 0.0)
    raise RuntimeError("stand-in solver exploded")


def dying_plan(kin_plan, robot, scene, options, progress, cancel):
    import os

    os._exit(3)
