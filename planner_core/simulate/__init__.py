"""A dynamic plan replayed in MuJoCo under a whole-body controller: does the robot really cross?

    rollout = simulate(plan, robot, scene, options=None, progress=None, cancel=None)
    summary = summarise(rollout, plan, robot, scene)      # crossed, fell, slip, penetration, ...
    write_rollout(out_dir, rollout, summary)               # model.xml, assets/, rollout.npz, summary.json

`plan` is a DynamicPlan (planner_core.dynamic). The MuJoCo model (model.py) is built from the same
robot profile with the plan's armature and friction; the controller (controller.py) is a whole-body
inverse-dynamics QP at options.control_period; the record (rollout.py) replays exactly (`replay`).
`progress(t, duration)` is called every 0.1 s of simulated time; `cancel` is a callable or an Event,
polled at every controller tick (a cancelled rollout returns what it has, status "cancelled").
"""

from __future__ import annotations

from ..dynamic.options import DynamicOptions
from ..dynamic.result import DynamicPlan
from .model import SimModel, build_model
from .options import Gains, SimulateOptions
from .record import read_rollout, replay, write_rollout
from .reference import Reference
from .rollout import Rollout, run_rollout
from .summary import Summary, summarise

__all__ = ["simulate", "sim_model_for", "SimulateOptions", "Gains", "Rollout", "Summary", "summarise",
           "write_rollout", "read_rollout", "replay", "SimModel"]


def sim_model_for(plan: DynamicPlan, robot, scene) -> SimModel:
    """The MuJoCo model of the plan's robot in its scene, with the plan's armature and μ."""
    contacts = (DynamicOptions.from_dict(plan.options) if plan.options else DynamicOptions()).contacts
    return build_model(robot, scene, plan.armature, contacts.mu, contacts.default_friction)


def simulate(plan: DynamicPlan, robot, scene, options: SimulateOptions | None = None, progress=None,
             cancel=None) -> Rollout:
    """Roll the plan out in MuJoCo (see the module docstring)."""
    options = SimulateOptions() if options is None else options
    return run_rollout(sim_model_for(plan, robot, scene), robot, Reference(plan, robot.model), options, progress, cancel)
