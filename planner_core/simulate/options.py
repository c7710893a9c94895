"""Options of the simulated rollout and of its whole-body controller (gains: docs/simulate.md)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import SpecError


@dataclass(frozen=True)
class Gains:
    """PD gains (Kp 1/s², Kd 1/s) and task weights of the whole-body QP (dimensionless multipliers of
    squared accelerations in SI units; forces in N). docs/simulate.md says why each has its value."""

    com_kp: float = 64.0           # centre of mass (linear momentum / mass)
    com_kd: float = 16.0
    angular_momentum_kd: float = 4.0   # 1/s on the centroidal angular momentum
    base_kp: float = 100.0         # pelvis orientation
    base_kd: float = 20.0
    posture_kp: float = 100.0      # every joint to the plan's
    posture_kd: float = 20.0
    swing_kp: float = 400.0        # swing soles (position and orientation)
    swing_kd: float = 40.0
    hand_kp: float = 400.0         # hand points not in contact
    hand_kd: float = 40.0
    contact_kd: float = 20.0       # contact points brought to rest (1/s)
    w_contact: float = 1e4         # contact points at rest
    w_momentum: float = 10.0
    w_angular: float = 1.0
    w_base: float = 10.0
    w_posture: float = 1.0
    w_swing: float = 100.0
    w_hand: float = 100.0
    w_force: float = 1e-3          # contact wrenches to the plan's (per N² or (N·m)²)
    w_regularisation: float = 1e-6  # accelerations and forces to zero, for a unique solution


@dataclass(frozen=True)
class SimulateOptions:
    """control_period: controller period (s); the physics steps at model.TIMESTEP in between hold
    its torques. touchdown_window: a planned contact switches on at the first measured touch within
    this many seconds of its planned start (earlier touches are left to the physics; later ones are
    missed and reported). touchdown_ramp: over this many seconds after a touchdown, the new contact's
    normal force is capped at a share of the robot's weight rising from 0 to 1. search_speed,
    search_depth: after the planned start, a frame that has not touched yet moves on into its
    surface at this speed (m/s), up to this depth (m). approach_depth: a hand's target reaches this far
    (m) past its surface at the planned touchdown (it meets the surface on time rather than lagging
    behind the plan's last approach). hand_press: once loaded (after its touchdown ramp), a hand in
    contact pushes on its surface with at least this normal force (N), so that where the plan's
    hand force fades the hand stays on the surface. friction_fraction: the controller keeps
    tangential forces within this fraction of μ (the physics uses μ). cop_fraction: corner points
    of a sole's force model, as a fraction of its half extents (docs/simulate.md: why 1).
    hold_after: seconds simulated after the plan's end, holding its last sample. fall_tilt: torso tilt
    (rad) from the plan's beyond which the robot has fallen; fall_drop: base drop (m) below the plan's
    that counts too (the rollout stops there)."""

    control_period: float = 2e-3
    touchdown_window: float = 0.3
    touchdown_ramp: float = 0.05
    search_speed: float = 0.2
    search_depth: float = 0.08
    approach_depth: float = 0.01
    friction_fraction: float = 1.0
    cop_fraction: float = 1.0
    hand_press: float = 5.0
    hold_after: float = 0.0
    fall_tilt: float = 0.7
    fall_drop: float = 0.25
    gains: Gains = Gains()

    def __post_init__(self):
        if not 0.0 < self.control_period <= 2e-3 + 1e-12:
            raise SpecError("SimulateOptions", "control_period", "must be in (0, 0.002] s (the controller runs at >= 500 Hz)")
        if not 0.0 < self.friction_fraction <= 1.0:
            raise SpecError("SimulateOptions", "friction_fraction", "must be in (0, 1]")
        if not 0.0 < self.cop_fraction <= 1.0:
            raise SpecError("SimulateOptions", "cop_fraction", "must be in (0, 1]")
        for name, unit in (("touchdown_window", "s"), ("touchdown_ramp", "s"), ("hold_after", "s"),
                           ("approach_depth", "m"), ("hand_press", "N")):
            if getattr(self, name) < 0.0:
                raise SpecError("SimulateOptions", name, f"must be non-negative ({unit})")
