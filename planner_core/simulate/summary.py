"""A rollout's verdict and figures (DIR/summary.json).

crossed: the rollout ran to the end without falling and, at its end, the base and both feet (their
planned frames) are where the motion must end (planner_core.ends: inside the environment's `[end]`
box, or else beyond every obstacle the torso's planned path crosses in x), the torso within
UPRIGHT_TILT of the plan's final torso orientation and the base within UPRIGHT_DROP of the plan's
final height (the plans end in the pose the planner chose, which may lean: the packaged crossings
end with the torso 14 to 46 degrees from vertical; `end_upright_tilt` gives that angle). Nothing
else holds the robot: the model has no welds, no equality constraints and no forces on the base,
and every surface has the plan's μ. Slip: the largest distance a contact point (sole centre, hand
touch point) moves from where its loaded contact began, over the samples where the controller holds
it in contact and MuJoCo measures more than SLIP_LOAD on it.
Penetration: the deepest robot–scene contact MuJoCo reported at any step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from ..ends import ends_past, obstacles_beyond
from ..sequence import FEET, HANDS

UPRIGHT_TILT = 0.35   # rad (20 deg)
UPRIGHT_DROP = 0.10   # m
#: A contact point counts as slipping only while its measured contact force exceeds this (N).
SLIP_LOAD = 1.0


@dataclass(frozen=True)
class Summary:
    """The verdict and figures (module docstring); lengths in m, times in s, forces in N.
    `planned_gaps`: per contact span (frame, planned start, surface, m, point, m), the signed distance
    between the frame's collision geometry and its surface in the plan's configuration at the planned
    start (> 0: the planned contact stops short of the surface, < 0: it is planned inside it), the
    nearest point on the surface's geom (world) and its margin to that face's edge (0: on the edge)."""

    crossed: bool
    status: str
    fell: float | None
    end_beyond_x: float
    end_base_x: float
    end_feet_x: dict
    end_tilt: float             # torso tilt from the plan's final torso orientation (rad)
    end_upright_tilt: float     # torso tilt from vertical (rad)
    end_drop: float
    max_slip_m: float
    slip_m: dict
    max_penetration_m: float
    tracking_rms_m: dict
    tracking_max_m: dict
    force_rms_n: dict
    force_planned_rms_n: dict
    events: tuple
    qp_failures: int
    simulated_seconds: float
    wall_seconds: float
    visual_hull_links: tuple
    planned_gaps: tuple = ()

    @property
    def realtime_ratio(self) -> float:
        return self.wall_seconds / max(self.simulated_seconds, 1e-9)

    def to_json_dict(self) -> dict:
        out = asdict(self)
        out["events"], out["visual_hull_links"] = list(self.events), list(self.visual_hull_links)
        out["planned_gaps"] = [[*row[:4], [float(x) for x in row[4]], None if np.isnan(row[5]) else float(row[5])]
                               for row in self.planned_gaps]   # JSON has no NaN: a mesh obstacle's margin is null
        out["realtime_ratio"] = self.realtime_ratio
        return out

    def rows(self) -> list[tuple[str, str]]:
        return [
            ("crossed", f"{self.crossed} ({self.status}{'' if self.fell is None else f', fell at {self.fell:.2f} s'})"),
            ("end: base / feet x, beyond", f"{self.end_base_x:.3f} / {', '.join(f'{x:.3f}' for x in self.end_feet_x.values())} m, "
                                           f"{self.end_beyond_x:.3f} m"),
            ("end: torso tilt from plan's (from vertical), base drop",
             f"{np.degrees(self.end_tilt):.1f} deg ({np.degrees(self.end_upright_tilt):.1f}), {100 * self.end_drop:.1f} cm"),
            ("max slip in contact", f"{100 * self.max_slip_m:.2f} cm ({', '.join(f'{f} {100 * s:.2f}' for f, s in self.slip_m.items())})"),
            ("max penetration", f"{1000 * self.max_penetration_m:.1f} mm"),
            ("tracking RMS / max", ", ".join(f"{f} {100 * self.tracking_rms_m[f]:.1f}/{100 * self.tracking_max_m[f]:.1f} cm"
                                             for f in self.tracking_rms_m)),
            ("contact force error RMS", ", ".join(f"{f} {self.force_rms_n[f]:.0f} N (plan {self.force_planned_rms_n[f]:.0f})"
                                                  for f in self.force_rms_n)),
            ("planned contact gaps (edge margin)", ", ".join(f"{f}@{t0:g}s {100 * g:+.1f} cm ({100 * m:.1f})"
                                                             for f, t0, _, g, _, m in self.planned_gaps)),
            ("QP failures", str(self.qp_failures)),
            ("wall time", f"{self.wall_seconds:.1f} s for {self.simulated_seconds:.2f} s simulated ({self.realtime_ratio:.2f}x real time)"),
        ]


def _slip(trace) -> dict:
    out = {}
    for frame in FEET + HANDS:
        points, since = trace.contact_point[frame], trace.contact_since[frame]
        loaded = np.linalg.norm(trace.force[frame], axis=1) > SLIP_LOAD
        worst = 0.0
        for start in np.unique(since[np.isfinite(since)]):
            rows = points[(since == start) & loaded]
            if len(rows):
                worst = max(worst, float(np.linalg.norm(rows - rows[0], axis=1).max()))
        out[frame] = worst
    return out


def tracking_errors(trace) -> dict[str, np.ndarray]:
    """Per planned frame, its distance (m) from the planned position at each controller tick."""
    return {f: np.linalg.norm(trace.positions[f] - trace.planned_positions[f], axis=1) for f in trace.positions}


def summarise(rollout, plan, robot, scene) -> Summary:
    trace = rollout.trace
    data = robot.create_data()
    torso = []
    for q in (plan.q[0], plan.q[-1]):
        pin.framesForwardKinematics(robot.model, data, q)
        torso.append(float(data.oMf[robot.frame_ids["T"]].translation[0]))
    beyond = obstacles_beyond(scene, *torso)
    feet_x = {f: float(trace.positions[f][-1][0]) for f in FEET}
    base_x = float(rollout.qpos[-1][0])
    tilt, upright, drop = float(trace.tilt[-1]), float(trace.upright[-1]), float(trace.drop[-1])
    finished = rollout.status == "finished" and rollout.fell is None
    past = ends_past(scene, (torso[0], torso[1]), rollout.qpos[-1][:3], {f: trace.positions[f][-1] for f in FEET})
    crossed = bool(finished and past and tilt <= UPRIGHT_TILT and drop <= UPRIGHT_DROP)
    error = tracking_errors(trace)
    force_error, force_planned = {}, {}
    for frame in FEET + HANDS:
        planned = trace.planned_force[frame]
        loaded = np.linalg.norm(planned, axis=1) > 0.0
        difference = np.linalg.norm(trace.force[frame][loaded] - planned[loaded], axis=1)
        force_error[frame] = float(np.sqrt(np.mean(difference ** 2))) if loaded.any() else 0.0
        force_planned[frame] = float(np.sqrt(np.mean(np.sum(planned[loaded] ** 2, axis=1)))) if loaded.any() else 0.0
    slip = _slip(trace)
    return Summary(
        crossed=crossed, status=rollout.status, fell=rollout.fell, end_beyond_x=beyond, end_base_x=base_x,
        end_feet_x=feet_x, end_tilt=tilt, end_upright_tilt=upright, end_drop=drop, max_slip_m=max(slip.values()), slip_m=slip,
        max_penetration_m=trace.penetration,
        tracking_rms_m={f: float(np.sqrt(np.mean(e ** 2))) for f, e in error.items()},
        tracking_max_m={f: float(e.max()) for f, e in error.items()},
        force_rms_n=force_error, force_planned_rms_n=force_planned, events=rollout.events,
        qp_failures=trace.qp_failures, simulated_seconds=float(rollout.time[-1]), wall_seconds=rollout.wall_seconds,
        visual_hull_links=rollout.sim_model.visual_hull_links, planned_gaps=rollout.planned_gaps,
    )
