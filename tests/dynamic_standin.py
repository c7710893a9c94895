"""TEST DOUBLES of planner_core.dynamic.plan_dynamic for the workbench's job machinery (never used by
the product). Same call signature, (kin_plan, robot, scene, options, progress, cancel), and the same
result type: a DynamicPlan (a standing robot, nothing solved)."""

from __future__ import annotations

import time
from types import MappingProxyType

import numpy as np

from planner_core.dynamic.result import ContactSpan, DynamicPlan, DynamicReport


def standing_plan(kin_plan, robot, scene, status: str, iterations: int, knots: int = 11) -> DynamicPlan:
    """The robot standing still over the kinematic plan's duration, both feet on the ground, with
    torques at 20 % of their limits and 150 N under each foot (5 N sideways under the right one)."""
    q0 = robot.standing_configuration(scene.start)
    t = np.linspace(0.0, kin_plan.duration, knots)
    ground = [ContactSpan(foot, 0.0, float(t[-1]), "ground", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.7) for foot in ("LF", "RF")]
    report = DynamicReport(
        status=status, converged=status == "converged", iterations=iterations, cost=2.0, gap=0.0, initial_guess="static",
        guesses=MappingProxyType({}), solve_seconds=0.0, build_seconds=0.0, knots=knots, max_torque_ratio=0.2,
        torque_ratio=MappingProxyType({}), max_friction_violation=0.0, max_cop_violation_m=0.0,
        max_joint_limit_violation_rad=0.0, max_velocity_ratio=0.0, max_contact_speed=0.0, max_impulse_velocity_jump=0.0,
        tracking=MappingProxyType({}), target_errors=(), max_target_error=0.0, min_clearance_m=0.1,
        min_clearance_pair="", ends_past_obstacles=True, ends_on_both_feet=True, collision_pairs=0,
    )
    return DynamicPlan(
        robot=robot.name, environment=scene.name, t=t, q=np.tile(q0, (knots, 1)), v=np.zeros((knots, robot.model.nv)),
        tau=0.2 * np.ones((knots, len(robot.torque_limit))) * robot.torque_limit, contacts=tuple(ground),
        forces=MappingProxyType({"LF": np.tile([0.0, 0.0, 150.0, 0.0, 0.0, 0.0], (knots, 1)),
                                 "RF": np.tile([5.0, 0.0, 150.0, 0.0, 0.0, 0.0], (knots, 1))}),
        joint_names=robot.joint_names, armature=np.zeros(len(robot.joint_names)), report=report,
    )


def slow_plan(kin_plan, robot, scene, options, progress, cancel):
    """Reports 1 iteration every 50 ms for up to 60 s; honours cancel between iterations."""
    for iteration in range(1, 1200):
        if cancel.is_set():
            return standing_plan(kin_plan, robot, scene, "cancelled", iteration - 1)
        progress(iteration, 1.0 / iteration, 0.0)
        time.sleep(0.05)
    return standing_plan(kin_plan, robot, scene, "max_iterations", 1199)


def quick_plan(kin_plan, robot, scene, options, progress, cancel):
    """Five iterations, then a converged standing plan."""
    for iteration in range(1, 6):
        progress(iteration, 10.0 / iteration, 0.0)
    return standing_plan(kin_plan, robot, scene, "converged", 5)


def crashing_plan(kin_plan, robot, scene, options, progress, cancel):
    progress(1, 1.0, 0.0)
    raise RuntimeError("stand-in solver exploded")


def dying_plan(kin_plan, robot, scene, options, progress, cancel):
    import os

    os._exit(3)


def quick_simulation(dynamic, robot, scene, options, progress, cancel):
    """TEST DOUBLE of workbench.simulate_job.simulate_plan: the dynamic plan's own motion as the
    "simulated" one, falling at half its duration."""
    from workbench.simulate_job import SimulatedMotion

    for percent in (25, 50, 75, 100):
        progress(percent, percent / 100.0 * float(dynamic.t[-1]), 0.0)
    t = np.asarray(dynamic.t)
    return SimulatedMotion(t=t, q=np.asarray(dynamic.q), crossed=False, fell=0.5 * float(t[-1]), status="fell", wall_seconds=0.01,
                           tracking={"T": 0.01 * t / t[-1], "LF": np.zeros(len(t))},
                           force={"LF": np.full(len(t), 150.0)}, planned_force={"LF": np.full(len(t), 160.0)})
