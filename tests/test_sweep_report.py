"""`mcplan sweep-report`'s map: every outcome in the legend, whole and inside the image."""

from __future__ import annotations

import itertools

import matplotlib.pyplot as plt

from planner_core.sweep.report import FEASIBLE_COLOUR, map_figure, outcome

LONG = ("kinematic: T: no passage wider than 30 cm (twice its clearance) between the left jamb's inner face, the "
        "sill's top and the lintel of the knee-knocker door, measured on a grid of 4 cm around the passage")


def test_legend_holds_every_outcome_whole_inside_the_figure():
    """A 200-character reason is wrapped, not cut: the legend's box lies inside the figure's and its
    labels, joined, are the outcomes."""
    rows = [{"a": float(a), "b": float(b)} for a, b in itertools.product(range(3), range(2))]
    outcomes = ["feasible", LONG, "dynamic: not converged (max_iterations)"] * 2
    colours = {"feasible": FEASIBLE_COLOUR, LONG: "#d62728", outcomes[2]: "#1f77b4"}
    figure = map_figure(["a", "b"], rows, outcomes, colours)
    try:
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        (legend,) = figure.legends
        box, frame = legend.get_window_extent(renderer), figure.bbox
        assert frame.x0 - 1 <= box.x0 and box.x1 <= frame.x1 + 1 and frame.y0 - 1 <= box.y0 and box.y1 <= frame.y1 + 1
        labels = [text.get_text() for text in legend.get_texts()]
        assert [" ".join(label.split()) for label in labels] == list(colours)
        assert max(len(line) for label in labels for line in label.splitlines()) < len(LONG)
        for text in legend.get_texts():   # every line of every label inside the figure, too
            extent = text.get_window_extent(renderer)
            assert frame.x0 - 1 <= extent.x0 and extent.x1 <= frame.x1 + 1
    finally:
        plt.close(figure)


def test_outcome_is_the_first_failing_stage_and_its_reasons_first_clause():
    row = {"kinematic.status": "infeasible", "kinematic.reason": "T: no passage; the narrowest point is near (0.2, 0, 0.7)",
           "dynamic.status": "skipped", "dynamic.reason": ""}
    assert outcome(row, ["kinematic", "dynamic"]) == "kinematic: T: no passage"
    row.update({"kinematic.status": "feasible", "dynamic.status": "solver_failure", "dynamic.reason": ""})
    assert outcome(row, ["kinematic", "dynamic"]) == "dynamic: solver_failure"
    row["dynamic.status"] = "feasible"
    assert outcome(row, ["kinematic", "dynamic"]) == "feasible"
