"""Contacts measured in MuJoCo, and the controller's contact switching.

A planned contact span (frame, t0, t1, surface) switches on at the first measured touch of the
frame's body with the scene within `touchdown_window` of t0 (a span that starts with the plan is on
from the start), and off at t1 (the plan lifts the frame on the clock). A span not touched by
t0 + window is missed: the controller goes on without it. Between t0 and touchdown the frame's
target moves on into the surface (`search_speed`, up to `search_depth`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import numpy as np

from ..sequence import FEET, HANDS
from .controller import ActiveContact


@dataclass(frozen=True, eq=False)
class Touches:
    """Robot–scene contacts of one physics step: per contact frame, the world points where its body
    touches (k×3) and the contact force on the robot (N, world, summed); the deepest penetration (m)."""

    points: dict
    force: dict
    penetration: float


@dataclass(frozen=True, eq=False)
class GeomMap:
    """Per MuJoCo geom: the index in `frames` of the contact frame whose body (or a descendant) owns
    it, -1 for the robot's other geoms, -2 for the scene's (world body)."""

    frames: tuple[str, ...]
    owner: np.ndarray


def geom_map(model: mujoco.MjModel, body_names: dict) -> GeomMap:
    """`body_names[frame]`: the MuJoCo body of each contact frame."""
    owner = np.where(model.geom_bodyid == 0, -2, -1)
    frames = tuple(body_names)
    for index, frame in enumerate(frames):
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_names[frame])
        for geom in range(model.ngeom):
            if _descends(model, int(model.geom_bodyid[geom]), root):
                owner[geom] = index
    return GeomMap(frames, owner)


def _descends(model, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return False


def _robot_contacts(data: mujoco.MjData, geoms: GeomMap) -> tuple[np.ndarray, np.ndarray]:
    """(contact indices between the robot and the scene, the robot geom's owner of each)."""
    owners = geoms.owner[data.contact.geom[:data.ncon]]
    scene = owners == -2
    robot = np.flatnonzero(scene.any(axis=1) & ~scene.all(axis=1))
    return robot, owners[robot].max(axis=1)


def penetration(data: mujoco.MjData, geoms: GeomMap) -> float:
    """The deepest robot–scene contact of the last step (m, 0 if none)."""
    if data.ncon == 0:
        return 0.0
    return _deepest(data, _robot_contacts(data, geoms)[0])


def _deepest(data: mujoco.MjData, contacts: np.ndarray) -> float:
    """The deepest penetration (m, >= 0) among the contacts with these indices."""
    return float(max(0.0, -data.contact.dist[contacts].min())) if len(contacts) else 0.0


def measure_touches(model: mujoco.MjModel, data: mujoco.MjData, geoms: GeomMap, forces: bool = True) -> Touches:
    """The robot–scene contacts MuJoCo found at the last step (their forces only if `forces`)."""
    points = {frame: np.zeros((0, 3)) for frame in geoms.frames}
    force = {frame: np.zeros(3) for frame in geoms.frames}
    if data.ncon == 0:
        return Touches(points, force, 0.0)
    robot, owner = _robot_contacts(data, geoms)
    wrench = np.zeros(6)
    for index, frame in enumerate(geoms.frames):
        mine = robot[owner == index]
        points[frame] = data.contact.pos[mine].copy()
        for i in mine if forces else ():
            mujoco.mj_contactForce(model, data, int(i), wrench)
            on_robot = data.contact.frame[i].reshape(3, 3).T @ wrench[:3]
            # MuJoCo's contact force acts on geom2 (its normal points from geom1 to geom2)
            force[frame] += on_robot if geoms.owner[data.contact.geom[i, 1]] != -2 else -on_robot
    return Touches(points, force, _deepest(data, robot))


class PlannedGap(NamedTuple):
    """Where a planned contact's geometry meets its surface at the span's start: `distance` (m,
    signed: 0 touches, > 0 stops short, < 0 planned inside), `point` the nearest (or deepest) point
    on the surface's geom (m, world), `edge_margin` how far that point lies inside the edge of the
    box face it is on (m; 0: on the edge; NaN for a mesh obstacle)."""

    distance: float
    point: np.ndarray
    edge_margin: float


def planned_gaps(model: mujoco.MjModel, geoms: GeomMap, spans, surface_geom: dict, configuration) -> list[PlannedGap]:
    """Per span: its PlannedGap between the frame's geoms and its surface's geom in the plan's
    configuration at the span's start (`configuration(t)` → MuJoCo qpos)."""
    data = mujoco.MjData(model)
    gaps = []
    for span in spans:
        data.qpos[:] = configuration(span.t0)
        mujoco.mj_kinematics(model, data)
        surface = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, surface_geom[span.surface])
        best, fromto = np.inf, np.zeros(6)
        for geom in np.flatnonzero(geoms.owner == geoms.frames.index(span.frame)):
            points = np.zeros(6)
            distance = mujoco.mj_geomDistance(model, data, int(geom), surface, 1.0, points)
            if distance < best:
                best, fromto = distance, points
        point = fromto[3:].copy()
        gaps.append(PlannedGap(float(best), point, _edge_margin(model, data, surface, point, np.asarray(span.normal))))
    return gaps


def _edge_margin(model: mujoco.MjModel, data: mujoco.MjData, geom: int, point: np.ndarray, normal: np.ndarray) -> float:
    """Distance (m) from `point` on box `geom` to the nearest edge of the face whose normal is
    closest to `normal` (NaN if the geom is not a box)."""
    if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_BOX:
        return float("nan")
    rotation = data.geom_xmat[geom].reshape(3, 3)
    local = rotation.T @ (point - data.geom_xpos[geom])
    across = int(np.argmax(np.abs(rotation.T @ normal)))
    return float(min(model.geom_size[geom][i] - abs(local[i]) for i in range(3) if i != across))


@dataclass
class Phase:
    """One planned span's state: on (since), missed, or waiting; the hand's touch point (joint frame);
    `gap` its planned_gaps entry."""

    span: object
    gap: float = 0.0
    since: float | None = None
    missed: bool = False
    point: np.ndarray | None = None
    last_touch: float = 0.0
    lost: float | None = None     # when a contact that was on came off (it may touch again)


@dataclass
class ContactSwitch:
    """The controller's contact set over time (see the module docstring). `gaps` lists the
    planned_gaps of `reference.contacts`, in order; `ramp` (s) is the time over which a contact's
    normal-force cap rises from 0 to the robot's weight after its touchdown."""

    reference: object
    window: float
    speed: float
    depth: float
    gaps: list
    ramp: float = 0.0
    release: float = 0.05
    lead: float = 0.0
    phases: dict = field(default_factory=dict)

    def __post_init__(self):
        gap = dict(zip(self.reference.contacts, self.gaps))
        self.phases = {frame: [Phase(span, gap[span]) for span in self.reference.spans_of(frame)] for frame in FEET + HANDS}
        for phases in self.phases.values():
            for phase in phases:
                if phase.span.t0 <= 0.0:
                    phase.since = 0.0

    def _all(self):
        return [phase for phases in self.phases.values() for phase in phases]

    def update(self, t: float, touches: Touches, local_point) -> list[str]:
        """Switch on the spans whose frame touches now, and off those whose frame has not touched for
        `release` s (they may touch again before their end); returns the events."""
        events = []
        for phase in self._all():
            span, frame = phase.span, phase.span.frame
            touching = len(touches.points[frame]) > 0
            if phase.since is not None:
                if touching or t <= phase.since:
                    phase.last_touch = t
                elif self._holds(phase, t) and t - phase.last_touch > self.release:
                    phase.since, phase.point, phase.lost = None, None, t
                    events.append(f"{frame} came off {span.surface} at {t:.3f} s")
                continue
            waiting = span.t0 - self.window <= t < span.t1 and not phase.missed
            if not waiting or (phase.lost is not None and t >= span.t1):
                continue
            if touching:
                phase.since = phase.last_touch = t
                if frame in HANDS:
                    phase.point = local_point(frame, touches.points[frame].mean(axis=0))
                events.append(f"{frame} on {span.surface} at {t:.3f} s (planned {span.t0:.3f} s)")
            elif phase.lost is None and t > span.t0 + self.window:
                phase.missed = True
                events.append(f"{frame} missed {span.surface}: no touch by {t:.3f} s (planned {span.t0:.3f} s)")
        return events

    def _holds(self, phase: Phase, t: float) -> bool:
        """Before the span's end; a span that ends with the plan holds on after it; and a span whose
        end is planned within the window of another frame's touchdown waits for that touchdown (or
        its miss), so that the robot never lets go before its next support is there."""
        span = phase.span
        if t < span.t1 or span.t1 >= self.reference.duration:
            return True
        return t < span.t1 + self.window and any(
            other.span.frame != span.frame and abs(other.span.t0 - span.t1) <= self.window
            and other.since is None and not other.missed for other in self._all())

    def active(self, t: float) -> list[ActiveContact]:
        out = []
        for frame in self.phases:
            phase = self.on_time(frame, t)
            if phase is not None:
                load = 1.0 if phase.span.t0 <= 0.0 or self.ramp <= 0.0 else min(1.0, max(t - phase.since, 0.0) / self.ramp)
                out.append(ActiveContact(frame, np.asarray(phase.span.normal), phase.span.mu, phase.point, max(load, 1e-3)))
        return out

    def search_offsets(self, t: float) -> dict:
        """World offsets (m) of the targets of frames approaching their surface: over the window
        before a span's start the target moves by its planned gap along the surface normal (so that
        the frame's geometry meets the surface at the planned time), then on into it at `speed`, up
        to `depth`, until it touches."""
        out = {}
        for phase in self._all():
            span = phase.span
            if phase.since is None and not phase.missed and span.t0 - self.window <= t < span.t1:
                ramp = min(1.0, (t - span.t0 + self.window) / self.window) if self.window > 0 else 1.0
                push = min(self.depth, self.speed * max(0.0, t - (span.t0 if phase.lost is None else phase.lost)))
                lead = self.lead if span.frame in HANDS else 0.0
                out[span.frame] = -np.asarray(span.normal) * (ramp * (phase.gap + lead) + push)
        return out

    def on_time(self, frame: str, t: float) -> Phase | None:
        """The phase of `frame` in use at t, if any."""
        for phase in self.phases[frame]:
            if phase.since is not None and phase.since <= t and self._holds(phase, t):
                return phase
        return None
