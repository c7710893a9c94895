"""uPlot panels of the dynamic result (a DynamicPlan): torques against their limits, contact forces
with the friction margin, and cost per iteration; and of a simulation (a SimulatedMotion): each
frame's tracking error, contact forces measured against planned."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import viser

from planner_core.dynamic.result import ContactSpan, DynamicPlan

from .colors import FRAME_COLORS


def _css(rgb) -> str:
    return f"rgb({rgb[0]}, {rgb[1]}, {rgb[2]})"


def torque_series(t: np.ndarray, tau: np.ndarray, torque_limit: np.ndarray) -> tuple[np.ndarray, ...]:
    """(t, max_i |tau_i| / limit_i, 1.0): the worst joint's torque as a fraction of its limit, at the
    knot times t (s)."""
    tau = np.asarray(tau, dtype=float)
    t = np.asarray(t, dtype=float)[: len(tau)]
    if tau.size == 0:
        return np.zeros(2), np.zeros(2), np.ones(2)
    ratio = np.max(np.abs(tau) / np.maximum(np.asarray(torque_limit, dtype=float)[None, : tau.shape[1]], 1e-9), axis=1)
    return t, ratio, np.ones_like(t)


def force_series(t: np.ndarray, forces: Mapping[str, np.ndarray],
                 spans: Sequence[ContactSpan]) -> tuple[list[str], tuple[np.ndarray, ...]]:
    """Per contact frame: normal force f·n (N) and friction margin μ f·n − ||f − (f·n) n|| (N), at the
    knot times t (s).

    n and μ come from the contact spans (the touched surface: vertical for the feet, horizontal for a
    hand on a jamb); outside its spans a frame carries no force and both are 0. Forces are the
    world-axes force part of each contact wrench (DynamicPlan.forces).
    """
    t = np.asarray(t, dtype=float)
    labels, columns = [], []
    for frame, values in forces.items():
        f = np.asarray(values, dtype=float)
        if f.ndim != 2 or len(f) == 0:
            continue
        n = min(len(t), len(f))
        t, f = t[:n], f[:n, :3]
        normal_force, margin = np.zeros(n), np.zeros(n)
        for span in (s for s in spans if s.frame == frame):
            inside = (t >= span.t0 - 1e-9) & (t <= span.t1 + 1e-9)
            axis = np.asarray(span.normal, dtype=float)
            axis = axis / np.linalg.norm(axis)
            along = f[inside] @ axis
            tangential = np.linalg.norm(f[inside] - along[:, None] * axis, axis=1)
            normal_force[inside] = along
            margin[inside] = span.mu * along - tangential
        labels += [f"{frame} normal", f"{frame} margin"]
        columns += [normal_force, margin]
    if not columns:
        return [], (np.zeros(2), np.zeros(2))
    return labels, (t, *columns)


def cost_series(history) -> tuple[np.ndarray, np.ndarray]:
    history = list(history)
    if not history:
        return np.zeros(2), np.zeros(2)
    it = np.array([h[0] for h in history], dtype=float)
    cost = np.array([h[1] for h in history], dtype=float)
    return it, np.log10(np.maximum(cost, 1e-12))


#: x is a number (seconds, iterations), not a UNIX time; legends list names only, without the live
#: values that widen them, so that they wrap below the chart instead of squeezing it.
NUMERIC_X = {"x": {"time": False}}
LEGEND = {"live": False}


def axes(x: str, y: str) -> tuple[dict, dict]:
    return {"label": x}, {"label": y}


class Plots:
    """The three uPlot panels (server-level: shared by every tab)."""

    def __init__(self, server: viser.ViserServer):
        self.server = server
        # hidden until they have data: a page then mounts three charts fewer at connect
        common = {"scales": NUMERIC_X, "legend": LEGEND, "aspect": 1.6, "visible": False}
        self.torques = server.gui.add_uplot(
            data=(np.zeros(2), np.zeros(2), np.ones(2)),
            series=({"label": "t (s)"}, {"label": "max |τ|/limit", "stroke": "rgb(231, 76, 60)", "width": 2},
                    {"label": "limit", "stroke": "rgb(120, 120, 120)", "dash": [4, 4], "width": 1}),
            title="Joint torque / limit", axes=axes("t (s)", "|τ| / limit"), **common,
        )
        self.forces = server.gui.add_uplot(
            data=(np.zeros(2), np.zeros(2)), series=({"label": "t (s)"}, {"label": "no contact forces yet"}),
            title="Contact forces, friction margin (dashed)", axes=axes("t (s)", "N"), **common,
        )
        self.cost = server.gui.add_uplot(
            data=(np.zeros(2), np.zeros(2)),
            series=({"label": "iteration"}, {"label": "log10 cost", "stroke": "rgb(52, 152, 219)", "width": 2}),
            title="Cost per iteration", axes=axes("iteration", "log10 cost"), **common,
        )

    def show_cost(self, history) -> None:
        self.cost.data = cost_series(history)
        self.cost.visible = bool(len(history))

    def show_result(self, plan: DynamicPlan, torque_limit: np.ndarray) -> None:
        self.torques.data = torque_series(plan.t, plan.tau, torque_limit)
        self.torques.visible = self.forces.visible = True
        labels, data = force_series(plan.t, plan.forces, plan.contacts)
        if labels:
            series = [{"label": "t (s)"}]
            for label in labels:
                frame = label.split()[0]
                dashed = "margin" in label
                series.append({"label": label, "stroke": _css(FRAME_COLORS.get(frame, (0, 0, 0))), "width": 1 if dashed else 2,
                               **({"dash": [5, 3]} if dashed else {})})
            self.forces.series = tuple(series)
            self.forces.data = data


def simulation_series(motion) -> tuple[tuple[dict, ...], tuple, tuple[dict, ...], tuple]:
    """(series, data) of the tracking plot (cm, per planned frame) and of the force plot (N, per
    contact frame: measured solid, planned dashed) of a SimulatedMotion, at its times t (s)."""
    t = np.asarray(motion.t, dtype=float)
    tracking = [{"label": "t (s)"}] + [{"label": f, "stroke": _css(FRAME_COLORS.get(f, (0, 0, 0))), "width": 2}
                                       for f in motion.tracking]
    tracking_data = (t, *(100.0 * np.asarray(v, dtype=float) for v in motion.tracking.values()))
    forces, force_data = [{"label": "t (s)"}], [t]
    for frame, measured in motion.force.items():
        stroke = _css(FRAME_COLORS.get(frame, (0, 0, 0)))
        forces += [{"label": f"{frame} MuJoCo", "stroke": stroke, "width": 2},
                   {"label": f"{frame} plan", "stroke": stroke, "width": 1, "dash": [5, 3]}]
        force_data += [np.asarray(measured, dtype=float),
                       np.asarray(motion.planned_force.get(frame, np.zeros(len(t))), dtype=float)]
    return tuple(tracking), tuple(tracking_data), tuple(forces), tuple(force_data)


class SimulationPlots:
    """The simulation's two uPlot panels, in the folder being built; hidden until a simulation is shown."""

    def __init__(self, gui):
        common = {"scales": NUMERIC_X, "legend": LEGEND, "aspect": 1.6, "visible": False}
        self.tracking = gui.add_uplot(data=(np.zeros(2), np.zeros(2)), series=({"label": "t (s)"}, {"label": "none yet"}),
                                      title="Simulated − planned frame (cm)", axes=axes("t (s)", "cm"), **common)
        self.forces = gui.add_uplot(data=(np.zeros(2), np.zeros(2)), series=({"label": "t (s)"}, {"label": "none yet"}),
                                    title="Contact force: MuJoCo, plan (dashed)", axes=axes("t (s)", "N"), **common)

    def show(self, motion) -> None:
        tracking, tracking_data, forces, force_data = simulation_series(motion)
        if len(tracking) > 1:
            self.tracking.series, self.tracking.data = tracking, tracking_data
        if len(forces) > 1:
            self.forces.series, self.forces.data = forces, force_data
        self.tracking.visible, self.forces.visible = len(tracking) > 1, len(forces) > 1

    def hide(self) -> None:
        self.tracking.visible = self.forces.visible = False
