"""The rollout: MuJoCo steps under the whole-body controller, recorded so that anyone can replay it.

Record alignment (what `replay` checks): from `mj_resetData` of the model, set qpos[0] and qvel[0];
then for each step k set ctrl = ctrl[k] and call `mj_step` once: the state is then qpos[k+1],
qvel[k+1]. The rollout itself advances MuJoCo by exactly that sequence of calls (the controller
reads the state and the contacts of the last step, and never calls mj_forward), so the record is
bit-exact on the machine that made it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

from ..dynamic.solve import is_cancelled
from ..sequence import FEET, HANDS
from .contacts import ContactSwitch, geom_map, measure_touches, penetration as deepest, planned_gaps
from .controller import WholeBodyController
from .kinematics import control_model
from .model import SimModel
from .options import SimulateOptions
from .reference import Reference
from .state import layout, to_mujoco, to_pinocchio, torques_to_ctrl

#: Period (s) of the trace (tracking, forces, slip); the controller runs at options.control_period.
TRACE_PERIOD = 0.01


@dataclass(frozen=True, eq=False)
class Trace:
    """What the rollout measured at each controller tick (arrays over ticks): time (s), the planned
    frames' positions simulated and planned (m, world), each contact frame's force on the robot
    measured in MuJoCo and planned (N, world), the sole or hand contact point of frames in contact
    (NaN otherwise), the QP failures, the torso's tilt from the plan's and from vertical (rad), and
    the base's height below the plan's (m)."""

    t: np.ndarray
    positions: dict
    planned_positions: dict
    force: dict
    planned_force: dict
    contact_point: dict
    contact_since: dict
    qp_failures: int
    tilt: np.ndarray
    upright: np.ndarray
    drop: np.ndarray
    penetration: float


@dataclass(frozen=True, eq=False)
class Rollout:
    """The physics record (module docstring) and its trace. `fell` is the time the robot fell (None
    if it did not); `events` lists contact switches and misses; `wall_seconds` the rollout's time."""

    time: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    timestep: float
    trace: Trace
    fell: float | None
    events: tuple[str, ...]
    status: str
    wall_seconds: float
    sim_model: SimModel = field(repr=False)
    planned_gaps: tuple = ()    # per contact span: frame, planned start (s), surface, then contacts.PlannedGap's fields


def _tilt(rotation: np.ndarray, planned: np.ndarray) -> float:
    """Angle (rad) between the torso's z axis and the plan's."""
    return float(np.arccos(np.clip(rotation[:, 2] @ planned[:, 2], -1.0, 1.0)))


class _Recorder:
    def __init__(self, frames, contact_frames):
        self.rows = {key: [] for key in ("t", "tilt", "upright", "drop")}
        self.frames = {kind: {f: [] for f in frames} for kind in ("sim", "plan")}
        self.contact = {kind: {f: [] for f in contact_frames} for kind in ("force", "planned", "point", "since")}
        self.failures = 0

    def trace(self, penetration: float) -> Trace:
        array = {k: np.asarray(v) for k, v in self.rows.items()}
        stack = {kind: {f: np.asarray(v) for f, v in by.items()} for kind, by in self.contact.items()}
        return Trace(t=array["t"], positions={f: np.asarray(v) for f, v in self.frames["sim"].items()},
                     planned_positions={f: np.asarray(v) for f, v in self.frames["plan"].items()},
                     force=stack["force"], planned_force=stack["planned"], contact_point=stack["point"],
                     contact_since=stack["since"], qp_failures=self.failures, tilt=array["tilt"], upright=array["upright"],
                     drop=array["drop"],
                     penetration=penetration)


def run_rollout(sim_model: SimModel, robot, reference: Reference, options: SimulateOptions, progress=None,
                cancel=None) -> Rollout:
    """Simulate `reference` (the plan) on `sim_model` under the whole-body controller."""
    started = time.perf_counter()
    model = sim_model.compile()
    data = mujoco.MjData(model)
    where = layout(model, sim_model.joint_names)
    control = control_model(robot, reference.plan.armature, options.cop_fraction)
    controller = WholeBodyController(control, robot.torque_limit, options)
    pin_model, pin_data = control.model, control.model.createData()
    geoms = geom_map(model, {f: sim_model.bodies[control.contact_joint[f]] for f in FEET + HANDS})
    def planned_qpos(t):
        sample = reference.at(t)
        return to_mujoco(sample.q, sample.v, where, model.nq, model.nv)[0]

    gaps = planned_gaps(model, geoms, reference.contacts, dict(sim_model.surfaces), planned_qpos)
    switch = ContactSwitch(reference, options.touchdown_window, options.search_speed, options.search_depth,
                           [gap.distance for gap in gaps], options.touchdown_ramp,
                           lead=options.approach_depth)
    mujoco.mj_resetData(model, data)
    data.qpos[:], data.qvel[:] = to_mujoco(reference.plan.q[0], reference.plan.v[0], where, model.nq, model.nv)
    dt = model.opt.timestep
    steps = int(round((reference.duration + options.hold_after) / dt))
    per_tick = max(1, int(round(options.control_period / dt)))
    per_trace = max(1, int(round(TRACE_PERIOD / (per_tick * dt)))) * per_tick
    qpos, qvel, ctrl = [data.qpos.copy()], [data.qvel.copy()], []
    recorder = _Recorder(tuple(robot.frame_ids), FEET + HANDS)
    events, fell, status, penetration = [], None, "finished", 0.0
    command = np.zeros(model.nu)

    def local_point(frame, point):
        return pin_data.oMi[control.contact_joint[frame]].actInv(point)

    for k in range(steps):
        t = k * dt
        if k % per_tick == 0:
            traced = k % per_trace == 0
            touches = measure_touches(model, data, geoms, forces=traced)
            q, v = to_pinocchio(data.qpos, data.qvel, where)
            pin.forwardKinematics(pin_model, pin_data, q)
            pin.updateFramePlacements(pin_model, pin_data)
            events += switch.update(t, touches, local_point)
            sample = reference.at(t)
            result = controller.command(q, v, sample, switch.active(t), switch.search_offsets(t))
            recorder.failures += result.status != "PROXQP_SOLVED"
            command = torques_to_ctrl(result.tau, where, model.nu)
            if traced:
                _record(recorder, robot, control, pin_model, pin_data, controller.reference_data, switch, touches, sample, t, q)
                if recorder.rows["tilt"][-1] > options.fall_tilt or recorder.rows["drop"][-1] > options.fall_drop:
                    fell, status = t, "fell"
                    break
            if progress is not None and k % (10 * per_trace) == 0:
                progress(t, reference.duration + options.hold_after)
            if is_cancelled(cancel):
                status = "cancelled"
                break
        data.ctrl[:] = command
        mujoco.mj_step(model, data)
        ctrl.append(command.copy())
        qpos.append(data.qpos.copy())
        qvel.append(data.qvel.copy())
        if data.ncon and -data.contact.dist[:data.ncon].min() > penetration:   # any contact deeper: is it the robot's?
            penetration = max(penetration, deepest(data, geoms))
        if not np.all(np.isfinite(data.qpos)):
            status = "diverged"
            break
    count = len(ctrl)
    return Rollout(time=np.arange(count + 1) * dt, qpos=np.array(qpos), qvel=np.array(qvel),
                   ctrl=np.array(ctrl).reshape(count, model.nu), timestep=float(dt), trace=recorder.trace(penetration),
                   fell=fell, events=tuple(events), status=status, wall_seconds=time.perf_counter() - started,
                   sim_model=sim_model, planned_gaps=tuple((c.frame, c.t0, c.surface, g.distance, tuple(g.point), g.edge_margin)
                                                           for c, g in zip(reference.contacts, gaps)))


def _record(recorder: _Recorder, robot, control, model, data, reference_data, switch, touches, sample, t, q) -> None:
    recorder.rows["t"].append(t)
    for frame, fid in robot.frame_ids.items():
        recorder.frames["sim"][frame].append(data.oMf[fid].translation.copy())
        recorder.frames["plan"][frame].append(reference_data.oMf[fid].translation.copy())
    for frame in FEET + HANDS:
        phase = switch.on_time(frame, t)
        joint = control.contact_joint[frame]
        if phase is None:
            point = np.full(3, np.nan)
        elif frame in FEET:
            point = data.oMf[control.sole_frame[frame]].translation.copy()
        else:
            point = data.oMi[joint].act(phase.point)
        recorder.contact["point"][frame].append(point)
        recorder.contact["since"][frame].append(np.nan if phase is None else phase.since)
        recorder.contact["force"][frame].append(touches.force[frame].copy())
        recorder.contact["planned"][frame].append(np.asarray(sample.forces[frame])[:3].copy())
    torso = data.oMf[robot.frame_ids["T"]]
    planned_base = reference_data.oMi[1].translation[2]
    recorder.rows["tilt"].append(_tilt(torso.rotation, reference_data.oMf[robot.frame_ids["T"]].rotation))
    recorder.rows["upright"].append(_tilt(torso.rotation, np.eye(3)))
    recorder.rows["drop"].append(float(planned_base - q[2]))
