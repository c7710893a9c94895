"""The dynamic stage's result (the Plan JSON "dynamic" block) and the report it carries.

Knots: every running node and the terminal node of the shooting problem, in time order (an impulse
node's pre-impact state is not a knot: the knot after it, at the same time, holds the post-impact
state). `tau[k]` is the torque applied from knot k to k+1 (the last knot keeps the last applied torque;
its forces are those that torque produces at the final state). `forces[f][k]` is the contact wrench on the robot from the environment in
world axes, taken about the planned frame f's origin (feet: [fx, fy, fz, mx, my, mz]; hands: [fx, fy,
fz]), acting on the body that touches: for a foot the last link of the chain below its frame (G1's
and ergoCub's foot frames sit on the ankle pitch link, the sole on the roll link below it); rows are
zero while f is not in contact. Contact spans carry their surface (name, point, normal)
and μ so that the verification needs nothing else.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from enum import StrEnum
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..geometry import frozen_array

JSON_VERSION = 1


class DynamicStatus(StrEnum):
    """How a solve ended, best first (plan_dynamic keeps the best of its solves)."""

    CONVERGED = "converged"              # Crocoddyl's threshold or the relative stop at a feasible iterate
    MAX_ITERATIONS = "max_iterations"    # the iteration budget is spent
    STALLED = "stalled"                  # FDDP's regularisation reached its maximum before the budget
    TIME_LIMIT = "time_limit"            # solver.time_limit_s passed
    CANCELLED = "cancelled"              # the caller's cancel turned true


@dataclass(frozen=True)
class ContactSpan:
    frame: str
    t0: float
    t1: float
    surface: str
    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    mu: float

    def to_json_dict(self) -> dict:
        return {"frame": self.frame, "t0": self.t0, "t1": self.t1, "surface": self.surface,
                "point": list(self.point), "normal": list(self.normal), "mu": self.mu}

    @classmethod
    def from_json_dict(cls, data: Mapping) -> "ContactSpan":
        return cls(frame=str(data["frame"]), t0=float(data["t0"]), t1=float(data["t1"]),
                   surface=str(data.get("surface", "")), point=tuple(float(x) for x in data.get("point", (0, 0, 0))),
                   normal=tuple(float(x) for x in data.get("normal", (0, 0, 1))), mu=float(data.get("mu", 0.0)))


@dataclass(frozen=True)
class FrameTracking:
    rms: float      # m, over all knots
    max: float      # m
    role: str       # "contact", "motion", "fixed", "free" (most common role over the horizon)


@dataclass(frozen=True)
class DynamicReport:
    """What the solve achieved. The physical figures are planner_core.motion_metrics' of the plan's
    knots, the values of planner_core.verify_dynamic's checks.

    Torque ratio: |tau| / limit. Friction violation: max over contact knots of
    max(0, |f_t| - μ f_n, -f_n) / (m g) (true circular cone). CoP violation: distance (m) of the
    centre of pressure outside the sole rectangle. Joint-limit violation in rad. Slip: largest speed
    (m/s) of a contact point while in contact. Clearance: smallest signed distance (m) between the
    robot's collision geometry and the obstacles (negative = penetration). `target_errors` lists the
    distance (m) at each segment's end between a contact frame and its Bézier target.
    """

    status: DynamicStatus
    converged: bool
    iterations: int
    cost: float
    gap: float
    initial_guess: str
    guesses: Mapping[str, Mapping[str, float | str]]
    solve_seconds: float
    build_seconds: float
    knots: int
    max_torque_ratio: float
    torque_ratio: Mapping[str, float]
    max_friction_violation: float
    max_cop_violation_m: float
    max_joint_limit_violation_rad: float
    max_velocity_ratio: float
    max_contact_speed: float
    max_impulse_velocity_jump: float
    tracking: Mapping[str, FrameTracking]
    target_errors: tuple[tuple[int, str, float], ...]
    max_target_error: float
    min_clearance_m: float
    min_clearance_pair: str
    ends_past_obstacles: bool
    ends_on_both_feet: bool
    collision_pairs: int
    solver: str = "boxfddp"    # the solver of the kept solve (older plan files have no field: BoxFDDP)
    warmup_iterations: int = 0  # of `iterations`, those of the warm-up (older plan files: none)

    def to_json_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["guesses"] = {k: dict(v) for k, v in self.guesses.items()}
        out["torque_ratio"] = dict(self.torque_ratio)
        out["tracking"] = {k: asdict(v) for k, v in self.tracking.items()}
        out["target_errors"] = [list(e) for e in self.target_errors]
        return out

    @classmethod
    def from_json_dict(cls, data: Mapping) -> "DynamicReport":
        data = dict(data)
        data["status"] = DynamicStatus(data["status"])
        data["guesses"] = MappingProxyType({k: MappingProxyType(dict(v)) for k, v in data["guesses"].items()})
        data["torque_ratio"] = MappingProxyType(dict(data["torque_ratio"]))
        data["tracking"] = MappingProxyType({k: FrameTracking(**v) for k, v in data["tracking"].items()})
        data["target_errors"] = tuple((int(j), str(f), float(e)) for j, f, e in data["target_errors"])
        return cls(**data)


@dataclass(frozen=True, eq=False)
class DynamicPlan:
    """Full-body trajectory (see the module docstring). `q` uses Pinocchio's layout (free-flyer first,
    quaternion xyzw); `armature` (kg·m² per actuated joint) is the rotor inertia the dynamics used."""

    robot: str
    environment: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    contacts: tuple[ContactSpan, ...]
    forces: Mapping[str, np.ndarray]
    joint_names: tuple[str, ...]
    armature: np.ndarray
    report: DynamicReport
    options: Mapping = field(default_factory=dict)

    @property
    def status(self) -> DynamicStatus:
        return self.report.status

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def to_json_dict(self) -> dict:
        return {
            "version": JSON_VERSION, "robot": self.robot, "environment": self.environment,
            "t": self.t.tolist(), "q": self.q.tolist(), "v": self.v.tolist(), "tau": self.tau.tolist(),
            "contacts": [c.to_json_dict() for c in self.contacts],
            "forces": {f: np.asarray(w).tolist() for f, w in self.forces.items()},
            "force_reference": "wrench on the robot, world axes, about the planned frame's origin",
            "joint_names": list(self.joint_names), "armature": self.armature.tolist(),
            "report": self.report.to_json_dict(), "options": dict(self.options),
        }

    @classmethod
    def from_json_dict(cls, data: Mapping) -> "DynamicPlan":
        return cls(
            robot=str(data.get("robot", "")), environment=str(data.get("environment", "")),
            t=frozen_array(data["t"]), q=frozen_array(data["q"]), v=frozen_array(data["v"]), tau=frozen_array(data["tau"]),
            contacts=tuple(ContactSpan.from_json_dict(c) for c in data["contacts"]),
            forces=MappingProxyType({f: frozen_array(w) for f, w in data["forces"].items()}),
            joint_names=tuple(data.get("joint_names", ())),
            armature=frozen_array(data.get("armature", [])),
            report=DynamicReport.from_json_dict(data["report"]),
            options=MappingProxyType(dict(data.get("options", {}))),
        )
