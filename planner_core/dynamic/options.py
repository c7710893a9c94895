"""Options of the dynamic stage, in groups: discretisation, contacts, limits, collision, model, solver
and the cost weights. Every field has one line of doc (units, meaning) and a range that is checked
when the options are made: a value outside it is a SpecError naming the field (`collision.margin`),
and, for a robot profile's `[dynamic_options]` or `[dynamic_weights]`, the file.

    options = DynamicOptions.for_robot(robot, {"solver.threads": 1})
    options.collision.margin, options.to_dict()["solver"]["max_iterations"]

Names are dotted `group.field` everywhere: in Python (`options.collision.margin`), in a profile
(`[dynamic_options]` `collision.margin = 0.03`, TOML's dotted keys), in bench/dynamic.py's `--option`
and in the plan JSON's nested `options`. Why each default is what it is: docs/tuning.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any, Mapping

from ..errors import SpecError

#: Coulomb friction coefficient of a surface the options do not name (rubber soles on steel deck plate).
DEFAULT_FRICTION = 0.6


@dataclass(frozen=True)
class Range:
    """A closed or half-open interval of numbers; `integer` asks for an int, `even` for an even one."""

    low: float
    high: float
    open_low: bool = False
    open_high: bool = False
    integer: bool = False
    even: bool = False

    def problem(self, value) -> str | None:
        """Why `value` is refused, or None."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (self.integer and not isinstance(value, int)):
            return f"expected {'an integer' if self.integer else 'a number'}, got {value!r}"
        inside = ((value > self.low if self.open_low else value >= self.low)
                  and (value < self.high if self.open_high else value <= self.high))   # False for NaN
        if not inside or (self.even and value % 2):
            return f"must be {'an even number ' if self.even else ''}in {self}, got {value!r}"
        return None

    def __str__(self) -> str:
        return f"{'(' if self.open_low else '['}{self.low:g}, {self.high:g}{')' if self.open_high else ']'}"


def number(default, low: float, high: float, doc: str, *, open_low=False, open_high=False, integer=False, even=False):
    """A numeric field: `doc` is its one line (units first), [low, high] its range."""
    return field(default=default, metadata={"doc": doc, "check": Range(low, high, open_low, open_high, integer, even)})


def choice(default: str, choices: tuple[str, ...], doc: str):
    return field(default=default, metadata={"doc": doc, "check": choices})


def flag(default: bool, doc: str):
    return field(default=default, metadata={"doc": doc, "check": bool})


def validate(owner) -> None:
    """Raise SpecError(type name, field, problem) for the first field of `owner` outside its range."""
    for item in fields(owner):
        check, value = item.metadata.get("check"), getattr(owner, item.name)
        if isinstance(check, Range):
            problem = check.problem(value)
        elif check is bool:
            problem = None if isinstance(value, bool) else f"expected true or false, got {value!r}"
        elif isinstance(check, tuple):
            problem = None if value in check else f"expected one of {', '.join(check)}, got {value!r}"
        else:
            continue
        if problem:
            raise SpecError(type(owner).__name__, item.name, problem)


class Validated:
    """Mixin of the option groups: every field is checked (validate) when made, then `check_more`."""

    def __post_init__(self):
        validate(self)
        self.check_more()

    def check_more(self) -> None:
        """Checks beyond each field's range (relations, containers)."""


WEIGHT = dict(low=0.0, high=1e12)   # every weight: non-negative (a negative one rewards what it penalises), finite


@dataclass(frozen=True)
class DynamicWeights(Validated):
    """Cost weights: dimensionless multipliers of squared residuals in SI units; running costs are
    integrated (× the knot's dt), impulse and terminal costs are not."""

    track_motion: float = number(3e4, doc="frames with a target in the segment (m)", **WEIGHT)
    track_fixed: float = number(3e4, doc="fixed frames not in contact: torso, knees, hands held still (m)", **WEIGHT)
    track_knee: float = number(1e2, doc="knees, whose position follows from the hip and foot (m)", **WEIGHT)
    track_free: float = number(1e1, doc="frames left to the optimiser, towards the kinematic plan's choice (m)", **WEIGHT)
    hand_alignment: float = number(3e3, doc="a holding hand's contact patch normal against the surface's (rad)", **WEIGHT)
    foot_rotation: float = number(1e3, doc="swing feet parallel to their stance orientation (rad)", **WEIGHT)
    torso_rotation: float = number(1e2, doc="torso at its standing orientation (rad)", **WEIGHT)
    posture: float = number(1e1, doc="joints towards the standing pose (rad)", **WEIGHT)
    velocity: float = number(1e2, doc="joint and base velocities (rad/s, m/s)", **WEIGHT)
    control: float = number(1e3, doc="torques normalised by their limits", **WEIGHT)
    friction: float = number(1e7, doc="barrier on the linearised friction cone (N, relative to body weight)", **WEIGHT)
    contact_velocity: float = number(3e6, doc="contact points at rest while in contact and at their lift-off knot (m/s, rad/s)", **WEIGHT)
    cop: float = number(1e7, doc="barrier on the centre-of-pressure box (N, N·m, relative to body weight)", **WEIGHT)
    torque_limits: float = number(1e2, doc="barrier on |tau| (N·m) when the solver is fddp", **WEIGHT)
    joint_limits: float = number(1e5, doc="barrier on joint position and velocity limits (rad, rad/s)", **WEIGHT)
    collision: float = number(3e6, doc="barrier on coal distances to the obstacles (m)", **WEIGHT)
    region: float = number(1e6, doc="barrier keeping frames in boxes inside their IRIS regions (m)", **WEIGHT)
    impulse_track: float = number(1e5, doc="landing frame placement at an impulse (m, rad)", **WEIGHT)
    terminal_track: float = number(1e5, doc="every frame's final reference (m)", **WEIGHT)
    terminal_posture: float = number(1e2, doc="the standing pose at the end (rad)", **WEIGHT)
    terminal_velocity: float = number(1e3, doc="standing still at the end (rad/s)", **WEIGHT)


@dataclass(frozen=True)
class Discretisation(Validated):
    """Where the knots are."""

    knots: tuple[int, ...] | None = field(default=None, metadata={"doc": "knots per segment, each in [2, 100000]; none: ceil(duration / dt) each"})
    dt: float = number(0.06, 0.0, 0.5, "s: knot spacing when knots is none", open_low=True)

    def check_more(self) -> None:
        if self.knots is not None:
            if isinstance(self.knots, (str, bytes)) or not all(isinstance(k, int) and not isinstance(k, bool) for k in self.knots):
                raise SpecError("Discretisation", "knots", f"expected a list of integers, got {self.knots!r}")
            if any(not 2 <= k <= 100_000 for k in self.knots):
                raise SpecError("Discretisation", "knots", f"every segment needs 2 to 100000 knots, got {list(self.knots)}")
            object.__setattr__(self, "knots", tuple(self.knots))


@dataclass(frozen=True)
class ContactOptions(Validated):
    """Contact models and the barriers on their forces."""

    friction: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}),
                                          metadata={"doc": "Coulomb μ per surface name, each in (0, 2]; others use default_friction"})
    default_friction: float = number(DEFAULT_FRICTION, 0.0, 2.0, "μ of a surface not in friction", open_low=True)
    friction_facets: int = number(4, 4, 32, "facets of the inner linearised friction cone (even)", integer=True, even=True)
    friction_margin: float = number(0.25, 0.0, 1.0, "fraction of μ kept free in the cone barrier (the checks use μ)", open_high=True)
    normal_force_margin: float = number(3e-3, 0.0, 1.0, "× body weight: least normal force of every contact in the cone barrier", open_high=True)
    hand_min_force: float = number(6.0, 0.0, 1e3, "N: least normal force of a holding hand in the cone barrier (the checks need 5 N)")
    cop_margin: float = number(0.25, 0.0, 1.0, "fraction of the sole half-extents kept free of the centre of pressure", open_high=True)
    damping: float = number(20.0, 0.0, 1e3, "1/s: Baumgarte velocity gain (stable iff damping·dt < 2)")
    stiffness: float = number(44.0, 0.0, 1e5, "1/s²: Baumgarte position gain (stable iff stiffness·dt² < 4 - 2 damping·dt)")
    inverse_damping: float = number(0.0, 0.0, 1.0, "damping of the contact dynamics' J M⁻¹ Jᵀ (Crocoddyl's JMinvJt_damping)")

    def check_more(self) -> None:
        friction = self.friction
        if not isinstance(friction, Mapping):
            raise SpecError("ContactOptions", "friction", f"expected a table of surface = μ, got {friction!r}")
        for name, mu in friction.items():
            problem = Range(0.0, 2.0, open_low=True).problem(mu)
            if problem:
                raise SpecError("ContactOptions", f"friction.{name}", problem)
        object.__setattr__(self, "friction", MappingProxyType(dict(friction)))

    def mu(self, surface_name: str) -> float:
        return float(self.friction.get(surface_name, self.default_friction))


@dataclass(frozen=True)
class LimitOptions(Validated):
    """Joint and torque limits as the solve sees them."""

    joint_margin: float = number(0.08, 0.0, 0.5, "rad kept from each joint position limit (less where the standing pose is closer)")
    velocity_fraction: float = number(0.9, 0.0, 1.0, "fraction of the joint speed limits in the limit barrier", open_low=True)
    torque_fraction: float = number(0.9, 0.0, 1.0, "fraction of the torque limits in the control box", open_low=True)
    torque_barrier_fraction: float = number(0.95, 0.0, 1.0, "fraction of those where the fddp solver's torque barrier acts", open_low=True)


@dataclass(frozen=True)
class CollisionOptions(Validated):
    """Keeping the robot off the obstacles."""

    enabled: bool = flag(True, "coal-distance barriers between the robot's collision geometry and the obstacles")
    region_barrier: bool = flag(True, "keep planned frames not in contact in boxes inside their IRIS regions")
    margin: float = number(0.025, 0.0, 0.5, "m: distance below which the collision barrier acts")
    held_margin: float = number(0.013, 0.0, 0.5, "m: the barrier's margin between a holding hand's arm (but the hand) and what the hand holds")
    activation: float = number(0.10, 0.0, 1.0, "m: pairs this close at a knot's configuration get a barrier there (>= margin)", open_low=True)
    rounds: int = number(2, 0, 10, "times the pairs are re-chosen at a solution, continuing if that adds any", integer=True)
    samples: int = number(1, 0, 10, "configurations between two knots that get the barrier too", integer=True)

    def check_more(self) -> None:
        if self.margin > self.activation:
            raise SpecError("CollisionOptions", "activation", f"{self.activation} m is below margin {self.margin} m: "
                                                               "pairs must get their barrier before it acts")


@dataclass(frozen=True)
class ModelOptions(Validated):
    """The robot model the solve uses."""

    locked_joints: tuple[str, ...] = field(default=(), metadata={"doc": "joints held at their standing value (profile: dynamic_locked_joints)"})
    armature: float = number(0.05, 0.0, 10.0, "kg·m²: least reflected rotor inertia of every actuated joint")

    def check_more(self) -> None:
        if isinstance(self.locked_joints, (str, bytes)) or not all(isinstance(n, str) for n in self.locked_joints):
            raise SpecError("ModelOptions", "locked_joints", f"expected a list of joint names, got {self.locked_joints!r}")
        object.__setattr__(self, "locked_joints", tuple(self.locked_joints))


@dataclass(frozen=True)
class SolverOptions(Validated):
    """The solver, its guess, budget and stopping tests."""

    method: str = choice("auto", ("auto", "boxfddp", "fddp"), "boxfddp (torque box), fddp (torque barrier), auto: fddp where boxfddp stalls")
    initial_guess: str = choice("ik", ("ik", "static", "best"), "ik (IK of the Bézier references), static (standing pose), best (both)")
    max_iterations: int = number(300, 1, 100_000, "iteration budget, the warm-up's included", integer=True)
    time_limit_s: float = number(600.0, 0.0, 86_400.0, "s: wall-time budget, checked after every iteration", open_low=True)
    threads: int = number(2, 1, 256, "Crocoddyl's OpenMP threads over the nodes (the iterates depend on it only by rounding: 2 threads pair the line search's rollouts, compiled with FMA)", integer=True)
    stop_threshold: float = number(1e-5, 0.0, 1e3, "FDDP's own stop (th_stop): absolute expected improvement")
    regularisation_growth: float = number(1e3, 1.0, 1e6, "factor FDDP's regularisation grows by after a step of at most 1 %", open_low=True)
    relative_stop: float = number(2e-3, 0.0, 1.0, "stop at a feasible iterate whose expected improvement is below this × cost (0: off)", open_high=True)
    plateau_window: int = number(10, 0, 1000, "also stop when the cost fell by less than relative_stop × cost over this many iterations (0: off)", integer=True)
    warmup_scale: float = number(1e-3, 0.0, 1.0, "friction, CoP and contact-velocity weights × this in the first solve (1: no warm-up)", open_low=True)
    warmup_relative_stop: float = number(5e-2, 0.0, 1.0, "relative_stop of the warm-up", open_high=True)
    largest_step: float = number(1.0, 2.0 ** -9, 1.0, "longest step length the line search tries (then halves, down to 2^-9 as Crocoddyl's)")


#: The groups of DynamicOptions: name -> class.
GROUPS = MappingProxyType({"discretisation": Discretisation, "contacts": ContactOptions, "limits": LimitOptions,
                           "collision": CollisionOptions, "model": ModelOptions, "solver": SolverOptions,
                           "weights": DynamicWeights})


@dataclass(frozen=True)
class DynamicOptions:
    """How the dynamic stage discretises, weighs and solves (paper IV-C); see the module docstring."""

    discretisation: Discretisation = Discretisation()
    contacts: ContactOptions = ContactOptions()
    limits: LimitOptions = LimitOptions()
    collision: CollisionOptions = CollisionOptions()
    model: ModelOptions = ModelOptions()
    solver: SolverOptions = SolverOptions()
    weights: DynamicWeights = DynamicWeights()

    def __post_init__(self):
        for name, cls in GROUPS.items():
            if not isinstance(getattr(self, name), cls):
                raise SpecError("DynamicOptions", name, f"expected a {cls.__name__}, got {getattr(self, name)!r}")

    @classmethod
    def for_robot(cls, robot, changes: Mapping[str, Any] | None = None) -> "DynamicOptions":
        """The defaults with the robot profile's `[dynamic_weights]` (the paper tuned its weights per
        robot too), `dynamic_locked_joints` and `[dynamic_options]`, then `changes` (as for `updated`).
        A bad name or value in the profile is a SpecError naming the profile and the field."""
        profile = {"weights": dict(robot.dynamic_weights), "model": {"locked_joints": list(robot.dynamic_locked_joints)}}
        try:
            options = cls().updated(profile)
        except SpecError as error:   # dynamic_weights.<name> or dynamic_locked_joints
            key = "dynamic_locked_joints" if error.field.startswith("model.") else "dynamic_" + error.field
            raise SpecError(robot.profile_path, key, error.problem) from None
        if "weights" in robot.dynamic_options or "model" in robot.dynamic_options:
            raise SpecError(robot.profile_path, "dynamic_options", "weights and locked joints have their own keys "
                                                                   "([dynamic_weights], dynamic_locked_joints)")
        try:
            options = options.updated(robot.dynamic_options)
        except SpecError as error:
            raise SpecError(robot.profile_path, f"dynamic_options.{error.field}", error.problem) from None
        return options.updated(changes or {})

    def updated(self, changes: Mapping[str, Any]) -> "DynamicOptions":
        """These options with `changes`: nested ({"collision": {"margin": 0.03}}) or dotted
        ({"collision.margin": 0.03}) group.field names; a SpecError names an unknown or bad one."""
        groups = {}
        for group, values in nested(changes).items():
            if group not in GROUPS:
                raise SpecError("DynamicOptions", group, f"unknown option{_hint(group)} (groups: {', '.join(GROUPS)})")
            if not isinstance(values, Mapping):
                raise SpecError("DynamicOptions", group, f"expected a table of {GROUPS[group].__name__} fields, got {values!r}")
            current = getattr(self, group)
            known = {f.name for f in fields(current)}
            for name in values:
                if name not in known:
                    raise SpecError("DynamicOptions", f"{group}.{name}", f"unknown option (known: {', '.join(sorted(known))})")
            values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items()}
            try:
                groups[group] = replace(current, **values)
            except SpecError as error:
                raise SpecError("DynamicOptions", f"{group}.{error.field}", error.problem) from None
        return replace(self, **groups)

    def to_dict(self) -> dict:
        """Nested plain values (JSON and TOML ready); `DynamicOptions().updated(d)` gives them back."""
        out = {}
        for group in GROUPS:
            values = {}
            for item in fields(getattr(self, group)):
                value = getattr(getattr(self, group), item.name)
                values[item.name] = dict(value) if isinstance(value, Mapping) else list(value) if isinstance(value, tuple) else value
            out[group] = values
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> "DynamicOptions":
        return cls().updated(data)


def nested(changes: Mapping[str, Any]) -> dict:
    """{"a.b": 1, "c": {"d": 2}} -> {"a": {"b": 1}, "c": {"d": 2}} (one level of groups)."""
    out: dict = {}
    for key, value in changes.items():
        group, dot, name = str(key).partition(".")
        if dot:
            out.setdefault(group, {})[name] = value
        elif isinstance(value, Mapping):
            out.setdefault(group, {}).update(value)
        else:
            out[group] = value
    return out


def _hint(name: str) -> str:
    """' (did you mean group.name?)' when `name` is a field of a group."""
    for group, cls in GROUPS.items():
        if name in {f.name for f in fields(cls)}:
            return f" (did you mean {group}.{name}?)"
    return ""


def option_rows() -> list[tuple[str, str, str, str]]:
    """(group.field, default, range, doc) of every option: what docs/formats.md lists."""
    rows = []
    defaults = DynamicOptions()
    for group in GROUPS:
        for item in fields(getattr(defaults, group)):
            check = item.metadata.get("check")
            allowed = (str(check) if isinstance(check, Range) else "true, false" if check is bool
                       else ", ".join(check) if isinstance(check, tuple) else "")
            value = getattr(getattr(defaults, group), item.name)
            default = (f"{value:g}" if isinstance(value, float) and not math.isnan(value) else
                       "none" if value is None else str(dict(value) if isinstance(value, Mapping) else list(value)
                                                 if isinstance(value, tuple) else value).lower())
            rows.append((f"{group}.{item.name}", default, allowed, item.metadata["doc"]))
    return rows
