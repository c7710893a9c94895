"""The workbench draws the planner's automatic seeds apart from the Seeds tab's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import viser

from planner_core.kinematic import KinematicPlanner
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import SeedSpec, load_sequence
from workbench.colors import FRAME_COLORS
from workbench.scene_view import SceneView

from test_kinematic import SEQUENCES


@pytest.fixture(scope="module")
def server():
    server = viser.ViserServer(host="127.0.0.1", port=0)
    yield server
    server.stop()


def test_auto_seeds_are_drawn_in_their_frames_colours_and_go_with_them(server):
    robot = load_robot("g1")
    scene = dataclasses.replace(load_scene("knee_knocker"), seeds=())
    sequence = dataclasses.replace(load_sequence(SEQUENCES / "g1_knee_knocker.seq.toml", scene, robot), seeds=())
    view = SceneView(server)
    plan = KinematicPlanner(scene, robot).plan(sequence)
    view.draw_plan(plan, sequence)
    auto = [s for s in plan.seeds if s.origin == "auto"]
    assert auto and len(view.auto_seed_handles) == len(auto)
    assert np.allclose([h.position for h in view.auto_seed_handles], [s.point for s in auto])
    assert [tuple(h.color) for h in view.auto_seed_handles] == [FRAME_COLORS[s.frame] for s in auto]
    clicked = []
    view.on_auto_seed_click = clicked.append
    (entry,) = view.auto_seed_handles[0]._impl.click_cb
    entry.callback(None)
    assert clicked == [auto[0]]
    # given the automatic seeds as the sequence's own, the cover needs none: nothing drawn
    given = tuple(SeedSpec(s.point, frozenset({s.frame})) for s in auto)
    plain = KinematicPlanner(scene, robot).plan(dataclasses.replace(sequence, seeds=given))
    assert {s.origin for s in plain.seeds} == {"sequence"}
    view.draw_plan(plain, plain.sequence)
    assert view.auto_seed_handles == []
