"""Regions in the workbench scene: none shown until asked; per frame as edges plus a faint fill; the
region holding the frame under the time cursor filled stronger; a click names its id, seed and volume."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

viser = pytest.importorskip("viser")

from planner_core.frames import FRAMES  # noqa: E402
from workbench.region_view import CURRENT_OPACITY, FILL_OPACITY, polytope_edges  # noqa: E402

from test_workbench import settle, workbench  # noqa: E402,F401


def test_box_edges_are_its_twelve_edges():
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    edges = polytope_edges(box.vertices, box.faces)
    assert len(edges) == 12
    lengths = sorted(np.round(np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1), 6))
    assert lengths == [1.0] * 4 + [2.0] * 4 + [3.0] * 4


def test_regions_hidden_until_asked_then_highlighted_under_the_cursor_and_clickable(workbench):
    wb = workbench
    settle(wb)
    view, plan = wb.view.regions, wb.session.result.plan
    for frame in FRAMES:
        wb.region_toggles[frame].value = False
    assert not any(h.visible for f in FRAMES for h in view.handles(f))
    wb.region_toggles["LF"].value = True
    assert view.handles("LF") and all(h.visible for h in view.handles("LF"))
    for t in (1.0, 4.5, 8.0):
        wb.time_slider.value = t
        piece = next(p for p in plan.trajectories["LF"].pieces if p.t0 <= t <= p.t1)
        strong = [i for i, key in view.by_frame["LF"] if view.drawn[key].fill.opacity == CURRENT_OPACITY]
        assert strong == [piece.region], (t, strong)
        assert sum(view.drawn[key].fill.opacity == FILL_OPACITY for _, key in view.by_frame["LF"]) == len(view.by_frame["LF"]) - 1
    region_id, key = view.by_frame["LF"][0]
    (entry,) = view.drawn[key].fill._impl.click_cb
    entry.callback(SimpleNamespace(client=None))
    region = plan.regions[region_id]
    assert f"LF region {region_id}: seed (" in wb.status_text and f"{1e3 * region.volume:.0f} L" in wb.status_text
    wb.region_toggles["LF"].value = False


def test_one_click_turns_an_automatic_seed_into_a_seed_of_the_sequence(workbench):
    wb = workbench
    settle(wb)
    auto = [s for s in wb.session.result.plan.seeds if s.origin == "auto"]
    assert auto and len(wb.view.auto_seed_handles) == len(auto)
    before = len(wb.session.sequence.seeds)
    (entry,) = wb.view.auto_seed_handles[0]._impl.click_cb
    entry.callback(SimpleNamespace(client=None))
    settle(wb)
    seeds = wb.session.sequence.seeds
    assert len(seeds) == before + 1 and np.allclose(seeds[-1].point, auto[0].point) and seeds[-1].frames == {auto[0].frame}
    assert wb.editor.seed_dropdown.value == f"seed {before + 1}"      # selected in the Seeds tab
    assert any(s.origin == "sequence" and np.allclose(s.point, auto[0].point) for s in wb.session.result.plan.seeds)
    wb.editor.seed = before
    wb.editor.on_delete_seed()
    settle(wb)
    assert len(wb.session.sequence.seeds) == before


def test_a_leg_whose_region_path_failed_is_drawn_dashed(workbench):
    from planner_core.errors import InfeasibleError, Violation
    from workbench.scene_view import dashed_segments
    from workbench.session import PlanResult

    dashes = dashed_segments(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    assert len(dashes) == 10 and np.allclose(dashes[1], [[0.1, 0, 0], [0.15, 0, 0]])
    wb = workbench
    settle(wb)
    good = wb.session.result
    sequence = good.sequence
    segment = next(j for j, s in enumerate(sequence.segments) if not isinstance(s.motion.get("LF", "auto"), str))
    error = InfeasibleError("region sequencing", (Violation(segment=segment, frame="LF", family="no collision-free region path", amount=0.3),))
    wb.on_plan(PlanResult(good.generation, sequence, None, error, str(error)))
    handle = wb.view.failed_leg_handle
    assert handle is not None
    points = np.asarray(handle.points, dtype=float)
    assert np.allclose(points[-1, 1], sequence.segments[segment].motion["LF"], atol=0.06)    # ends near the target
    start = good.plan.trajectories["LF"].position([float(sequence.times[segment])])[0]
    assert np.allclose(points[0, 0], start, atol=1e-3)
    assert "segment" in wb.status_text and f"segment {segment + 1}, LF" in wb.status_text
    assert len(wb.view.failed_leg_handles) == 1                # no narrowest point given: none marked
    narrow = InfeasibleError("region sequencing", (Violation(segment=segment, frame="LF", family="no passage",
                                                             amount=0.05, point=(0.33, 0.0, 0.36)),))
    wb.on_plan(PlanResult(good.generation, sequence, None, narrow, str(narrow)))
    marker = wb.view.failed_leg_handles[1]
    assert np.allclose(marker.position, (0.33, 0.0, 0.36), atol=1e-3)
    wb.on_plan(good)
    assert wb.view.failed_leg_handle is None and not wb.view.failed_leg_handles
