"""Options of the dynamic stage: every field documented with its default and where it comes from."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from types import MappingProxyType
from typing import Mapping

from ..errors import SpecError

#: Coulomb friction coefficient used for a surface the options do not name. 0.6 is a conservative
#: value for rubber soles on steel deck plate (dry rubber on steel is typically quoted 0.6-0.8).
DEFAULT_FRICTION = 0.6


@dataclass(frozen=True)
class DynamicWeights:
    """Cost weights (dimensionless multipliers of squared residuals in SI units).

    Friction 1e7, contact velocity 1e6 and CoP 1e6 are the values with which the G1 knee-knocker
    crossing passes every independent check (friction 1e-4·mg, slip 0.7 cm/s, CoP inside the sole);
    at 1e4/1e5/1e4 it converged faster but left friction at 7.5e-2·mg and slip at 1.9 cm/s.

    Velocity 1e2 (it was 1e1): what limits FDDP's steps is its closed-loop rollout, not the cost. At 1e1,
    151-169 of G1's 375 knots had a closed-loop step map (Fx - Fu K) with spectral radius above 1 (at most
    1.44: knees, hips and the arm on the jamb), and the rollout diverged at steps 1 and 0.5. At 1e2 it is
    11-18 knots (at most 1.19), and the crossings converge in about half the iterations (G1 68 against 140,
    Valkyrie 52 against 74), every check passing; at 1e3 G1 fails the CoP, slip and clearance checks
    (measured). ergoCub's profile sets 50 (with its own 3 cm collision margin: see robots/ergocub.toml).
    Posture 10 (it was 1), for the same reason: with velocity 1e2, G1 then takes 53 iterations instead of
    68, Valkyrie 45 instead of 52, ergoCub 92 instead of 94, every check passing. At 30 G1 takes 44, but
    ergoCub's toe goes 1.2 cm into the sill; at 100 G1 takes 37 and a contact slips at 1.04 cm/s.

    Running costs are integrated (multiplied by the knot's dt); impulse and terminal costs are not.
    Every weight is non-negative (a negative one would reward what it is meant to penalise).
    """

    track_motion: float = 3e4      # frames with a target in the segment (m)
    track_fixed: float = 3e4       # fixed frames not in contact (torso, knees, hands held still)
    track_knee: float = 1e2        # knees (their position follows from the hip and foot)
    track_free: float = 1e1        # frames left to the optimiser (the kinematic plan's choice)
    foot_rotation: float = 1e3     # swing feet stay parallel to their stance orientation (rad)
    torso_rotation: float = 1e2    # torso stays at its standing orientation (rad)
    posture: float = 1e1           # joints to the standing pose (rad)
    velocity: float = 1e2          # joint and base velocities (rad/s, m/s)
    control: float = 1e3           # torques normalised by their limits
    friction: float = 1e7          # barrier on the linearised friction cone (N)
    contact_velocity: float = 1e6  # contact points at rest while in contact (m/s, rad/s)
    cop: float = 1e6               # barrier on the centre-of-pressure box (N, N·m)
    torque_limits: float = 1e2     # barrier on |tau| (N·m) with solver = "fddp"
    joint_limits: float = 1e5      # barrier on joint position and velocity limits
    collision: float = 1e6         # barrier on collision distance (m)
    region: float = 1e6            # barrier keeping frames in boxes inside their IRIS regions (m)
    impulse_track: float = 1e5     # landing frame position at an impulse (m)
    terminal_track: float = 1e5    # every frame's final reference (m)
    terminal_posture: float = 1e2  # the standing pose at the end (rad)
    terminal_velocity: float = 1e3  # standing still at the end (rad/s)

    def __post_init__(self):
        for item in fields(self):
            value = getattr(self, item.name)
            if not value >= 0.0:   # NaN too
                raise SpecError("DynamicWeights", item.name, f"must be non-negative, got {value}")


@dataclass(frozen=True)
class DynamicOptions:
    """How the dynamic stage discretises, weighs and solves (paper IV-C).

    knots:  knots per segment; None means `ceil(duration / dt)` each. The paper used
            (80, 150, 80, 150, 100) for G1's five knee-knocker segments.
    dt:     knot spacing (s) when `knots` is None. 0.06 (it was 0.04): with the contact gains scaled to
            keep contact_damping·dt and contact_stiffness·dt² about as they were (30 and 100 at 0.04 s),
            the knee-knocker crossings take about as many iterations over 2/3 of the knots. Measured
            with barriers at the knots only: G1 36 iterations against 32, Valkyrie 54 against 46,
            ergoCub 67 against 70, every check passing; with 30 and 100 at 0.06 s, ergoCub took 99.
            ergoCub's profile sets 0.07 (robots/ergocub.toml says why).
    friction: Coulomb μ per surface name; others use `default_friction` (DEFAULT_FRICTION).
    friction_facets: facets of the inner linearised cone (Crocoddyl FrictionCone, inner approximation).
    friction_margin: fraction of μ kept free in the cone barrier (the solve uses (1 - margin) μ; the
            report and the verification use μ). The barrier is soft: an optimum that leans on the cone
            sits slightly outside it. On the G1 crossing a hand on a jamb carried 34 N at 0.62 of its
            normal force with μ = 0.6 (violation 1.8e-3 m g); with 0.1 the violation is 0 (measured).
    normal_force_margin: lower bound on every contact's normal force in the cone barrier, as a
            fraction of body weight: it keeps an unloaded hand from pulling (-f_n) or sliding at f_n ≈ 0.
            On the G1 crossing the left hand pulled 0.5 N (1.5e-3 m g) at 0; at 3e-3 it pushes 1 N.
    cop_margin: fraction of the sole half-extents kept free of the centre of pressure (0 = whole sole).
    joint_limit_margin: rad kept from each joint position limit in the barrier (less where the
            standing pose itself is closer to the limit). The barrier is soft:
            at 0.02 ergoCub ended 0.042 rad beyond a limit; at 0.08 it stays within, and G1 still
            passes every check (measured on the knee-knocker).
    region_barrier: keep every planned frame not in contact inside an axis-aligned box within the
            IRIS region of its Bézier piece at that knot (native Crocoddyl bounds, cheap).
    collision: also put a barrier on coal distances between the robot's collision geometry and the
            obstacles (at knots whose IK pose comes within `collision_activation` m): it covers what
            the frames' boxes cannot (G1's thighs, ergoCub's toes). The residual is compiled (4.4 µs per
            pair). Measured on the G1 crossing: region boxes alone converge in 198 iterations but leave
            a thigh 5.7 cm inside the sill; with both it converges clear of the sill.
    collision_margin: distance (m) below which the barrier acts.
    collision_activation: pairs within this distance (m) at a knot's configuration get a barrier there.
    collision_samples: configurations between two consecutive knots, evenly spaced, that get the
            barrier too (on the pairs that have one at both knots): the knots are 0.06 s apart and a
            swinging foot moves up to ~0.8 m/s, so with barriers at the knots only the links cut into
            the sill between them (measured on the knee-knocker at 0.04 s knots: ergoCub 2.3 cm,
            Valkyrie 1.5 cm, both clear at every knot). Each is a coal-distance residual at
            q[k] ⊕ (-s dt v[k]) of knot k's state, the configuration a fraction s of the interval
            before it (see collision.distance_residual).
    collision_rounds: after a solve, re-choose the pairs at the solution and, if that adds any,
            continue from it (at most this many times, within the same budget). The first pairs come
            from the IK guess, which can be far from where the links go: on Valkyrie an elbow ended
            18 cm inside a jamb that no barrier covered (measured).
    locked_joints: joints held at their standing value during the solve (Robot.with_locked_joints): the
            problem is built on the robot without them, and the plan puts them back (at rest, with the
            torque that holds them, from Pinocchio's RNEA on the full model: DynamicPlan's joints are
            always the robot's). The default is the profile's `dynamic_locked_joints`: G1's wrists and
            Valkyrie's neck, which no planned frame needs (a hand is a point contact). Measured on the
            knee-knocker: per iteration calcDiff 0.77x, backward pass 0.63x on G1; G1 33 iterations
            instead of 44, Valkyrie 44 instead of 45, every check passing. ergoCub keeps its wrists:
            held, they left a palm 1.2 cm inside a jamb after 188 iterations.
    armature: reflected rotor inertia (kg·m²) given to every actuated joint whose model has less. The
            URDFs here have none; without it G1's wrists (3e-4 kg·m² about their axes) make the
            Euler-discretised dynamics so stiff that FDDP's backward pass fails at every regularisation.
            The value is recorded in the plan and the verification uses the same model.
    contact_damping: Baumgarte velocity gain (1/s) of the contact models. With contact_stiffness it must
            keep the Euler-discretised contact stable at every segment's knot spacing dt:
            contact_damping·dt < 2 and contact_stiffness·dt² < 4 - 2 contact_damping·dt (a SpecError
            otherwise; at dt 0.08 30 /s broke the first and FDDP stalled at once). 20 /s and 44 /s² (at
            dt 0.06: 1.2 and 0.16) are 30 and 100 at dt 0.04 scaled by dt and dt²; for finer knots the
            same gains stay stable, for coarser ones scale them alike.
    contact_stiffness: Baumgarte position gain (1/s²) towards the planned contact placement. With 0 the
            Euler-discretised contacts drifted: on the G1 crossing a stance sole moved 2 cm and sank
            1.4 cm into the floor, on Valkyrie 7.7 cm and 4.7 cm, each within the 1 cm/s slip bar.
            At 100 (0.04 s knots) they stay within 5 mm on all three crossings; at 0.04 s knots 50
            let Valkyrie slip at 1.01 cm/s and ergoCub fail joint limits, slip and clearance. At 44
            and 0.06 s knots every contact stays within 1 cm (bench/dynamic.py: "contacts hold").
    initial_guess: "ik" (inverse kinematics of the Bézier references per knot; the default: on the
            G1 knee-knocker it converges in 53 iterations at cost 4839 passing every check, where the
            paper's "static" guess converges in 68 at 4940 with friction at 1.9e-3 m g; with the
            earlier weights (velocity 1e1, posture 1) static stalled at 2.1e4 with a knee 15 cm
            inside the sill), "static" (standing pose with
            gravity-compensating torques), or "best" (solve from both and keep the better:
            converged first, then lower cost).
    warmup_scale: the first solve from the guess runs with the friction, CoP and contact-velocity
            weights scaled by this factor, until feasible and stationary by the relative stop (see
            relative_stop) at warmup_relative_stop; the full problem then goes on from there (1 turns
            it off).
            The guess's contact forces lie far outside the cones (friction is 98 % of its cost on G1),
            and with the full weights FDDP spent ~70 iterations at steps of 1.5-6 % closing the gaps;
            the warm-up reaches a feasible iterate in ~25 on G1, ~60 on ergoCub (measured). The collision
            pairs are re-chosen at the warm-up's iterate (see collision_rounds).
    warmup_relative_stop: 5e-2 (it was 1e-2): the full problem reshapes the iterate anyway, so the
            warm-up's fine convergence was wasted. Measured on the knee-knocker: G1 30 iterations
            instead of 33, Valkyrie 43 instead of 44, ergoCub 74 instead of 92, every check passing
            (ergoCub friction 9.1e-4 m g, against 3.9e-4); 1e-1 gave the same; at 3e-3 G1 took 36
            and friction failed at 1.6e-3.
    max_iterations, time_limit_s: solver budget (the warm-up's iterations count in it); the time
            limit is checked after every iteration.
    threads: Crocoddyl's OpenMP threads for its loops over the nodes (calc, calcDiff); 2, the cores of
            this machine, by default. Each node is computed alike, so the iterates do not depend on it.
            Measured on the G1 crossing: 8.7 s against 11.4 s with 1 thread (calcDiff 113 ms against
            205 ms). With 2 or more, the line search also tries two step lengths at a time
            (_riccati.cpp: the same steps, up to rounding; ergoCub's solve took 28.6 and 25.3 s
            against 30.4 and 33.3 s, run alternately). Eigen's own products stay on one thread
            (solve.set_openmp_threads: DESIGN.md's 2-core pitfall); the workbench's background job
            uses 1, since the GUI and its kinematic replans share the machine.
    stop_threshold: FDDP's own stopping criterion (th_stop, absolute: expected cost improvement).
    regularisation_growth: the factor FDDP's regularisation grows by after a step of at most 1 % (its
            reg_incFactor; Crocoddyl's default is 10). Where the line search fails at every step length,
            the next step needed about 1e-2 from 1e-9: in tens that took 7 iterations in a row on the
            ergoCub crossing, twice, in thousands 3 (84 -> 77 iterations; G1 and Valkyrie, which have
            no such runs of failures, unchanged at 33 and 51; measured).
    relative_stop: also stop, converged, at a dynamically feasible iterate (gap <= 1e-9) whose
            expected improvement (Crocoddyl's `stop`) is below relative_stop × cost. 2e-3 (it was
            1e-3): on the knee-knocker crossings the iterations 1e-3 adds lower Valkyrie's cost by
            0.02 % (44 -> 51 iterations) and ergoCub's by 0.3 % (58 -> 71) and change no check of the
            verification; G1 stops at 33 either way (measured). At 3e-3 Valkyrie stopped 0.98 cm into
            the sill, against -0.79 cm at 2e-3. Earlier, on the G1 crossing, the absolute 1e-5 went on
            from iteration ~100 to 168, lowering the cost by 0.5 % and changing no check.
    plateau_window: also stop, converged, at a feasible iterate whose cost fell by less than
            relative_stop × cost over the last plateau_window iterations (from a feasible iterate; 0
            turns it off). On the ergoCub crossing the expected improvement stayed above the relative
            test for 60 iterations while the cost fell 0.8 %; with a window of 10 it stops after 134
            iterations instead of 170, every check still passing (G1: unchanged; Valkyrie: 74 against 72).
    solver: "boxfddp" (torque bounds as control box), "fddp" (torque limits as a barrier at
            torque_barrier_fraction of them), or "auto" (the default): BoxFDDP, then FDDP from the
            same guess when BoxFDDP stalls. Measured on the knee-knocker: BoxFDDP passes every
            physical check on G1 in about 100 iterations (FDDP: 159, friction 1.4e-3); on Valkyrie
            BoxFDDP stalls after 17-89 (the guess's torques lie far outside the box) where FDDP
            converges.
    """

    knots: tuple[int, ...] | None = None
    dt: float = 0.06
    friction: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    default_friction: float = DEFAULT_FRICTION
    friction_facets: int = 4
    friction_margin: float = 0.1
    normal_force_margin: float = 3e-3
    cop_margin: float = 0.1
    joint_limit_margin: float = 0.08
    velocity_limit_fraction: float = 0.9
    torque_limit_fraction: float = 1.0
    torque_barrier_fraction: float = 0.95
    collision: bool = True
    region_barrier: bool = True
    collision_margin: float = 0.02
    collision_activation: float = 0.10
    collision_rounds: int = 2
    collision_samples: int = 1
    contact_damping: float = 20.0
    contact_stiffness: float = 44.0
    locked_joints: tuple[str, ...] = ()
    armature: float = 0.05
    contact_inverse_damping: float = 0.0
    warmup_scale: float = 1e-3
    warmup_relative_stop: float = 5e-2
    initial_guess: str = "ik"
    max_iterations: int = 300
    time_limit_s: float = 600.0
    threads: int = 2
    stop_threshold: float = 1e-5
    regularisation_growth: float = 1e3
    relative_stop: float = 2e-3
    plateau_window: int = 10
    solver: str = "auto"
    weights: DynamicWeights = field(default_factory=DynamicWeights)

    def __post_init__(self):
        if self.initial_guess not in ("static", "ik", "best"):
            raise SpecError("DynamicOptions", "initial_guess", f"expected static, ik or best, got {self.initial_guess!r}")
        if self.solver not in ("auto", "boxfddp", "fddp"):
            raise SpecError("DynamicOptions", "solver", f"expected auto, boxfddp or fddp, got {self.solver!r}")
        if self.dt <= 0.0:
            raise SpecError("DynamicOptions", "dt", "must be positive")
        if self.knots is not None and any(int(k) < 2 for k in self.knots):
            raise SpecError("DynamicOptions", "knots", "every segment needs at least 2 knots")
        if self.collision_margin > self.collision_activation:
            raise SpecError("DynamicOptions", "collision_activation",
                            f"{self.collision_activation} m is below collision_margin {self.collision_margin} m: "
                            "pairs must get their barrier before it acts")
        if self.collision_rounds < 0:
            raise SpecError("DynamicOptions", "collision_rounds", "must be non-negative")
        if self.collision_samples < 0:
            raise SpecError("DynamicOptions", "collision_samples", "must be non-negative (0: at the knots only)")
        if self.plateau_window < 0:
            raise SpecError("DynamicOptions", "plateau_window", "must be non-negative (0 turns it off)")
        if self.relative_stop < 0.0:
            raise SpecError("DynamicOptions", "relative_stop", "must be non-negative (0 turns it off)")
        if not 0.0 < self.warmup_scale <= 1.0:
            raise SpecError("DynamicOptions", "warmup_scale", "must be in (0, 1] (1 turns the warm-up off)")
        if not 0.0 <= self.friction_margin < 1.0:
            raise SpecError("DynamicOptions", "friction_margin", "must be in [0, 1)")
        if not self.regularisation_growth > 1.0:
            raise SpecError("DynamicOptions", "regularisation_growth", "must be above 1")
        if self.threads < 1:
            raise SpecError("DynamicOptions", "threads", "must be at least 1")
        object.__setattr__(self, "friction", MappingProxyType(dict(self.friction)))
        object.__setattr__(self, "locked_joints", tuple(self.locked_joints))

    @classmethod
    def for_robot(cls, robot, **changes) -> "DynamicOptions":
        """The defaults with the robot profile's `[dynamic_weights]` (the paper tuned its weights per
        robot too), `dynamic_locked_joints` and `[dynamic_options]`, then `changes` (option fields)."""
        known = {f.name for f in fields(DynamicWeights)}
        for name in robot.dynamic_weights:
            if name not in known:
                raise SpecError(robot.profile_path, f"dynamic_weights.{name}", f"unknown weight (known: {', '.join(sorted(known))})")
        settable = {f.name for f in fields(cls)} - {"weights", "locked_joints"}
        for name in robot.dynamic_options:
            if name not in settable:
                hint = {"weights": " (use [dynamic_weights])", "locked_joints": " (use dynamic_locked_joints)"}.get(name, "")
                raise SpecError(robot.profile_path, f"dynamic_options.{name}",
                                f"not a profile option{hint} (known: {', '.join(sorted(settable))})")
        try:
            defaults = cls(weights=DynamicWeights(**robot.dynamic_weights), locked_joints=robot.dynamic_locked_joints,
                           **robot.dynamic_options)
        except SpecError as error:   # a value refused by __post_init__: name the profile's field
            raise SpecError(robot.profile_path, f"dynamic_options.{error.field}", error.problem) from None
        except (TypeError, ValueError) as error:
            raise SpecError(robot.profile_path, "dynamic_options", f"a value of the wrong type: {error}") from None
        return replace(defaults, **changes)

    def mu(self, surface_name: str) -> float:
        return float(self.friction.get(surface_name, self.default_friction))

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("weights", "friction")}
        out["knots"] = list(self.knots) if self.knots is not None else None
        out["friction"] = dict(self.friction)
        out["locked_joints"] = list(self.locked_joints)
        out["weights"] = asdict(self.weights)
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> "DynamicOptions":
        data = dict(data)
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise SpecError("DynamicOptions", sorted(unknown)[0], f"unknown option (known: {', '.join(sorted(known))})")
        weights = data.pop("weights", None)
        if data.get("knots") is not None:
            data["knots"] = tuple(int(k) for k in data["knots"])
        options = cls(**data)
        if weights is not None:
            options = replace(options, weights=DynamicWeights(**weights))
        return options
