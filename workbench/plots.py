"""uPlot panels of the dynamic result: torques against their limits, contact forces with the friction
margin, and cost per iteration. Only reads the result dict (the plan JSON's "dynamic" part)."""

from __future__ import annotations

import numpy as np
import viser

from planner_core.dynamic.options import DEFAULT_FRICTION

from .colors import FRAME_COLORS


def _css(rgb) -> str:
    return f"rgb({rgb[0]}, {rgb[1]}, {rgb[2]})"


def torque_series(result: dict, torque_limit: np.ndarray) -> tuple[np.ndarray, ...]:
    """(t, max_i |tau_i| / limit_i, 1.0): the worst joint's torque as a fraction of its limit."""
    tau = np.asarray(result.get("tau", []), dtype=float)
    t = np.asarray(result.get("t", []), dtype=float)[: len(tau)]
    if tau.size == 0:
        return np.zeros(2), np.zeros(2), np.ones(2)
    ratio = np.max(np.abs(tau) / np.maximum(np.asarray(torque_limit, dtype=float)[None, : tau.shape[1]], 1e-9), axis=1)
    return t, ratio, np.ones_like(t)


def force_series(result: dict, mu: float = DEFAULT_FRICTION) -> tuple[list[str], tuple[np.ndarray, ...]]:
    """Per contact frame: normal force f_z (N) and friction margin μ f_z − ||f_xy|| (N).

    Forces are world-axes contact forces; the margin uses z as the cone axis (feet on the ground);
    hands on jambs have a horizontal cone and their margin is the report's number, not this plot's.
    """
    forces = result.get("forces", {}) or {}
    t = np.asarray(result.get("t", []), dtype=float)
    labels, columns = [], []
    for frame, values in forces.items():
        f = np.asarray(values, dtype=float)
        if f.ndim != 2 or len(f) == 0:
            continue
        n = min(len(t), len(f))
        normal = f[:n, 2]
        margin = mu * normal - np.linalg.norm(f[:n, :2], axis=1)
        labels += [f"{frame} normal (N)", f"{frame} friction margin (N)"]
        columns += [normal, margin]
        t = t[:n]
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


class Plots:
    """The three uPlot panels (server-level: shared by every tab)."""

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self.torques = server.gui.add_uplot(
            data=(np.zeros(2), np.zeros(2), np.ones(2)),
            series=({"label": "t (s)"}, {"label": "max |τ|/limit", "stroke": "rgb(231, 76, 60)", "width": 2},
                    {"label": "limit", "stroke": "rgb(120, 120, 120)", "dash": [4, 4], "width": 1}),
            title="Joint torque / limit", aspect=2.0,
        )
        self.forces = server.gui.add_uplot(
            data=(np.zeros(2), np.zeros(2)), series=({"label": "t (s)"}, {"label": "no contact forces yet"}),
            title="Contact forces and friction margin", aspect=2.0,
        )
        self.cost = server.gui.add_uplot(
            data=(np.zeros(2), np.zeros(2)),
            series=({"label": "iteration"}, {"label": "log10 cost", "stroke": "rgb(52, 152, 219)", "width": 2}),
            title="Cost per iteration", aspect=2.0,
        )

    def show_cost(self, history) -> None:
        self.cost.data = cost_series(history)

    def show_result(self, result: dict, torque_limit: np.ndarray) -> None:
        self.torques.data = torque_series(result, torque_limit)
        labels, data = force_series(result)
        if labels:
            series = [{"label": "t (s)"}]
            for label in labels:
                frame = label.split()[0]
                dashed = "margin" in label
                series.append({"label": label, "stroke": _css(FRAME_COLORS.get(frame, (0, 0, 0))), "width": 1 if dashed else 2,
                               **({"dash": [5, 3]} if dashed else {})})
            self.forces.series = tuple(series)
            self.forces.data = data
        history = result.get("history")
        if history:
            self.show_cost(history)
