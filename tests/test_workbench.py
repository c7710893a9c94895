"""Headless workbench tests: drive the server-level GUI handles as a browser would (set values, press
buttons by calling their click callbacks) and check that the plan was recomputed and the scene
changed; the sequence TOML writer round-trip; the dynamic job machinery against test doubles
(tests/dynamic_standin.py) in a real spawned worker process.
"""

from __future__ import annotations

import base64
import os
import re
import signal
import time
import tomllib
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

viser = pytest.importorskip("viser")

from planner_core.dynamic.result import ContactSpan, DynamicPlan  # noqa: E402
from planner_core.frames import FRAMES  # noqa: E402
from planner_core.inputs import load_plan  # noqa: E402
from planner_core.plan_io import plan_to_dict  # noqa: E402
from planner_core.sequence import parse_sequence  # noqa: E402
from workbench import app, seqfile  # noqa: E402
from workbench.app import build_app  # noqa: E402
from workbench.files import Workspace  # noqa: E402
from workbench.jobs import DynamicJob, JobRequest  # noqa: E402
from workbench.plots import force_series  # noqa: E402
from workbench.session import Session, packaged_sequences  # noqa: E402

KNEE_KNOCKER = packaged_sequences()["g1_knee_knocker"]
PLAN_TIMEOUT_S = 30.0


def press(button) -> None:
    """What a browser click does: run the button's click callbacks."""
    for callback in list(button._impl.update_cb):
        callback(SimpleNamespace(client=None, client_id=None, target=button))


@pytest.fixture(scope="module")
def workbench(tmp_path_factory):
    session = Session.open(str(KNEE_KNOCKER))
    server = viser.ViserServer(host="127.0.0.1", port=0)
    workspace = Workspace.at(tmp_path_factory.mktemp("workdir"))
    wb = build_app(server, session, dynamic_target="dynamic_standin:quick_plan", workspace=workspace)
    session.wait_for(0, PLAN_TIMEOUT_S)
    yield wb
    wb.close()
    server.stop()


def settle(wb) -> None:
    wb.session.wait_for(wb.session.generation, PLAN_TIMEOUT_S)


# ----------------------------------------------------------------------------------------------
# TOML writer


def test_sequence_round_trip(tmp_path):
    original = parse_sequence(KNEE_KNOCKER)
    edited = seqfile.set_normal(original, 0, "LH", [-1.0, 0.2, 0.0])
    edited = seqfile.add_seed(edited, [0.5, 0.0, 0.9], frames=["LH", "T"])
    edited = seqfile.set_role(edited, 1, "LK", "auto")
    path = seqfile.save_sequence(edited, tmp_path / "out.seq.toml")
    again = parse_sequence(path)
    assert seqfile.sequences_equal(edited, again, tol=1e-12)  # repr() floats read back exactly; normals are re-normalised
    assert not seqfile.sequences_equal(original, again)


def test_failed_save_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "keep.seq.toml"
    path.write_text("robot = 'g1'\n")
    sequence = parse_sequence(KNEE_KNOCKER)

    def broken_replace(*_):
        raise OSError("disk full")

    monkeypatch.setattr(seqfile.os, "replace", broken_replace)
    with pytest.raises(OSError):
        seqfile.save_sequence(sequence, path)
    assert path.read_text() == "robot = 'g1'\n"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.seq.toml"]


def test_segment_edits_are_pure():
    sequence = parse_sequence(KNEE_KNOCKER)
    longer = seqfile.duplicate_segment(sequence, 0)
    assert len(longer.segments) == 6 and len(sequence.segments) == 5
    moved = seqfile.move_segment(sequence, 0, 1)
    assert moved.segments[1] is not None and set(moved.segments[1].motion) == {"LH", "T"}
    with pytest.raises(ValueError):
        seqfile.delete_segment(seqfile.delete_segment(seqfile.delete_segment(seqfile.delete_segment(seqfile.delete_segment(sequence, 0), 0), 0), 0), 0)


# ----------------------------------------------------------------------------------------------
# GUI → plan → scene


def test_initial_plan_is_drawn(workbench):
    wb = workbench
    assert wb.session.result.ok, wb.session.result.message
    assert "plan ok" in wb.status_text and "bezier" in wb.status_text
    assert set(wb.view.trajectory_handles) == {"T", "LF", "RF", "LK", "RK", "LH", "RH"}
    assert len(wb.view.robot_view.handles) == wb.session.robot.visual_model.ngeoms
    assert sum(len(wb.view.regions.handles(f)) for f in FRAMES) == len(wb.session.result.plan.regions)


def test_target_edit_replans_and_redraws(workbench):
    wb = workbench
    wb.editor.segment_dropdown.value = "1"
    before_draws = wb.view.draw_count
    before_points = np.array(wb.view.trajectory_handles["LH"].points)
    target = np.array(wb.editor.targets["LH"].value)
    wb.editor.targets["LH"].value = tuple(target + [0.0, 0.0, 0.04])
    settle(wb)
    result = wb.session.result
    assert result.ok, result.message
    assert np.allclose(result.sequence.segments[0].motion["LH"], target + [0, 0, 0.04])
    assert wb.view.draw_count > before_draws
    after_points = np.array(wb.view.trajectory_handles["LH"].points)
    assert np.max(np.abs(after_points - before_points)) > 0.01
    end = result.plan.trajectories["LH"].position([3.0])[0]
    assert np.linalg.norm(end - (target + [0, 0, 0.04])) < 0.02
    # the gizmo follows the number field
    assert np.allclose(wb.editor.gizmos["LH"].position, target + [0, 0, 0.04])


def test_polyline_follows_the_trajectory_and_a_redraw_keeps_its_nodes(workbench):
    """The drawn polyline lies on the planned curve (every piece sampled from its start to its end);
    re-drawing moves the existing nodes instead of adding new ones."""
    from workbench.scene_view import trajectory_polyline

    wb = workbench
    plan = wb.session.result.plan
    for frame, trajectory in plan.trajectories.items():
        points = trajectory_polyline(trajectory)
        times = np.concatenate([np.linspace(p.t0, p.t1, max(2, int(np.ceil(40 * p.duration)) + 1))[(k > 0):]
                                for k, p in enumerate(trajectory.pieces)])
        assert np.allclose(points, trajectory.position(times), atol=1e-9), frame
        assert np.allclose(points[-1], trajectory.position([plan.duration])[0], atol=1e-9)
    handles = dict(wb.view.trajectory_handles)
    wb.view.highlight_error({"LH"})
    assert wb.view.trajectory_handles["LH"].thickness > wb.view.trajectory_handles["T"].thickness
    assert tuple(wb.view.trajectory_handles["LH"].colors) == (220, 30, 30)
    wb.view.draw_plan(plan, wb.session.sequence)
    assert wb.view.trajectory_handles == handles and not wb.view.highlighted_frames
    assert tuple(wb.view.trajectory_handles["LH"].colors) != (220, 30, 30)


def test_gizmo_drag_replans(workbench):
    wb = workbench
    wb.editor.segment_dropdown.value = "1"
    gizmo = wb.editor.gizmos["T"]
    new = np.asarray(gizmo.position) + [0.02, 0.0, 0.0]
    gizmo.position = new
    for callback in gizmo._impl_aux.update_cb:
        callback(SimpleNamespace(client=None, client_id=None, target=gizmo))
    settle(wb)
    assert np.allclose(wb.session.sequence.segments[0].motion["T"], new)
    assert np.allclose(wb.editor.targets["T"].value, new)


def test_infeasible_target_is_named_and_highlighted(workbench):
    wb = workbench
    wb.editor.segment_dropdown.value = "1"
    good = np.array(wb.editor.targets["LH"].value)
    wb.editor.targets["LH"].value = (0.355, 0.0, 0.2)   # inside the sill
    settle(wb)
    result = wb.session.result
    assert not result.ok
    assert "LH" in wb.status_text and "sill" in wb.status_text
    assert "LH" in wb.view.highlighted_frames
    assert wb.editor.roles["LH"].label.startswith("⚠")
    assert wb.editor.folders["LH"].label == "Frame LH ⚠" and wb.editor.folders["T"].label == "Frame T"
    wb.editor.targets["LH"].value = tuple(good)
    settle(wb)
    assert wb.session.result.ok and not wb.view.highlighted_frames
    assert wb.editor.folders["LH"].label == "Frame LH"


def test_picking_a_segment_shows_it_and_gizmos_are_grabbable(workbench):
    wb = workbench
    wb.editor.segment_dropdown.value = "2"
    times = wb.session.sequence.times
    assert wb.time_slider.value == pytest.approx(0.5 * (times[1] + times[2]), abs=0.01)
    assert wb.time == pytest.approx(wb.time_slider.value)
    gizmo = next(iter(wb.editor.gizmos.values()))
    assert 0.25 <= gizmo.scale <= 0.6 and gizmo.depth_test is False
    # a greyed (not moving) frame's fields show where the plan has it at the segment's end
    segment = wb.session.sequence.segments[1]
    still = next(f for f in FRAMES if segment.role(f) != "motion")
    assert wb.editor.targets[still].disabled
    where = wb.session.result.plan.trajectories[still].position([times[2]])[0]
    assert np.allclose(wb.editor.targets[still].value, where, atol=1e-6)
    wb.editor.segment_dropdown.value = "1"


def gui_folders(wb) -> dict[str, list]:
    """The live folders of the server's GUI by label (what a connecting browser is sent)."""
    folders: dict[str, list] = {}
    for handle in wb.server.gui._container_handle_from_uuid.values():
        if isinstance(handle, viser.GuiFolderHandle) and not handle._impl.removed:
            folders.setdefault(handle.label, []).append(handle)
    return folders


def test_picking_a_segment_opens_the_folders_of_its_moving_frames(workbench):
    """The folders of the frames given a target in the picked segment open, the others close; every
    folder stays at its place (order) and its new inputs edit the sequence."""
    wb = workbench
    wb.editor.segment_dropdown.value = "1"
    orders = {f: wb.editor.folders[f].order for f in FRAMES}
    old_target = wb.editor.targets["RF"]
    wb.editor.segment_dropdown.value = "4"        # T, RF, RK move
    expanded = {f for f in FRAMES if wb.editor.folders[f]._impl.props.expand_by_default}
    assert expanded == {"T", "RF", "RK"}
    assert {f: wb.editor.folders[f].order for f in FRAMES} == orders
    assert old_target._impl.removed and not wb.editor.targets["RF"]._impl.removed
    live = gui_folders(wb)
    assert all(len(live[f"Frame {f}"]) == 1 for f in FRAMES)      # no folder left behind twice
    assert wb.editor.targets["RF"] in live["Frame RF"][0]._children.values()
    moved = np.array(wb.editor.targets["RF"].value) + [0.0, 0.02, 0.0]
    wb.editor.targets["RF"].value = tuple(moved)           # the new field edits segment 4's target
    assert np.allclose(wb.session.sequence.segments[3].motion["RF"], moved)
    wb.editor.targets["RF"].value = tuple(moved - [0.0, 0.02, 0.0])
    settle(wb)
    wb.editor.segment_dropdown.value = "1"
    assert {f for f in FRAMES if wb.editor.folders[f]._impl.props.expand_by_default} == {"LH", "T"}


def test_messages_number_segments_from_one_with_the_field_path():
    from planner_core.errors import InfeasibleError, SpecError, Violation

    error = SpecError("a.seq.toml", "segments[1].motion.LH", "expected 3 numbers")
    assert str(error) == "a.seq.toml: segment 2 (segments[1].motion.LH): expected 3 numbers"
    assert str(SpecError("a.seq.toml", "seeds[0].point", "x")) == "a.seq.toml: seed 1 (seeds[0].point): x"
    assert str(SpecError("a.seq.toml", "robot", "x")) == "a.seq.toml: robot: x"
    infeasible = InfeasibleError("bezier", (Violation(segment=0, frame="LH", family="outside its reach polytope", amount=0.1),))
    assert "segment 1, LH" in str(infeasible)


def test_segment_buttons_and_roles(workbench):
    wb = workbench
    sequence = wb.session.sequence
    wb.editor.segment_dropdown.value = "5"
    press(wb.editor.duplicate_button)
    assert len(wb.session.sequence.segments) == 6
    assert wb.editor.segment_dropdown.value == "6"
    wb.editor.duration.value = 1.5
    assert wb.session.sequence.segments[5].duration == 1.5
    wb.editor.roles["T"].value = "free"
    assert "T" in wb.session.sequence.segments[5].free
    press(wb.editor.up_button)
    assert wb.session.sequence.segments[4].duration == 1.5
    press(wb.editor.delete_button)
    assert len(wb.session.sequence.segments) == 5
    settle(wb)
    assert wb.time_slider.max == pytest.approx(float(wb.session.sequence.times[-1]))
    assert seqfile.sequences_equal(wb.session.sequence, sequence)


def test_seed_inside_obstacle_turns_red_and_says_why(workbench):
    wb = workbench
    press(wb.editor.add_seed_button)
    settle(wb)
    index = len(wb.session.sequence.seeds) - 1
    assert wb.session.seed_previews[index].region is not None
    assert index in wb.view.seed_region_handles
    wb.editor.seed_point.value = (0.355, 0.0, 0.2)
    settle(wb)
    assert "inside obstacle 'sill'" in wb.editor.seed_status.content
    assert wb.view.seed_handles[index].color == (220, 30, 30)
    assert index not in wb.view.seed_region_handles
    press(wb.editor.delete_seed_button)
    settle(wb)
    assert wb.session.result.ok, wb.session.result.message


def test_time_slider_poses_robot_and_reach(workbench):
    wb = workbench
    wb.reach_dropdown.value = "LH"
    assert wb.view.reach_handle is not None
    wb.time_slider.value = 7.5
    torso = wb.session.result.plan.trajectories["T"].position([7.5])[0]
    assert np.allclose(wb.view.reach_handle.position, torso)
    assert np.allclose(wb.view.marker_handles["T"].position, torso)
    wb.region_toggles["LH"].value = False
    assert all(not h.visible for h in wb.view.regions.handles("LH"))
    wb.region_toggles["LH"].value = True


def test_save_and_open(workbench):
    wb, files = workbench, workbench.editor.files
    path = files.workspace.workdir / "mine.seq.toml"
    files.path.value = "mine.seq.toml"
    press(files.save_button)
    assert seqfile.sequences_equal(parse_sequence(path), wb.session.sequence)
    assert wb.session.path == path and files.path.value == "mine.seq.toml"
    press(files.open_button)
    settle(wb)
    assert wb.session.path == path and wb.session.result.ok


def is_error(wb) -> bool:
    return wb.status_text.startswith("<span style='color:#dc1e1e'>")


@pytest.mark.parametrize("name", ["../x.toml", "/tmp/mcplan_outside.seq.toml", "~/x.seq.toml", ".bashrc_like"])
def test_saves_outside_the_work_folder_are_refused_with_a_status(workbench, name):
    wb, files = workbench, workbench.editor.files
    files.path.value = name
    press(files.save_button)
    assert is_error(wb) and "save:" in wb.status_text
    assert not (files.workspace.workdir.parent / "x.toml").exists() and not Path("/tmp/mcplan_outside.seq.toml").exists()


def test_opening_a_foreign_file_is_refused_without_echoing_it(workbench):
    wb, files = workbench, workbench.editor.files
    files.path.value = "/etc/shadow"
    press(files.open_button)
    assert is_error(wb) and "only *.seq.toml" in wb.status_text and "root:" not in wb.status_text
    outside = files.workspace.workdir.parent / "foreign.toml"
    outside.write_text('api_token = "hunter2"\n')
    files.path.value = str(outside)
    press(files.open_button)
    assert is_error(wb) and "outside the work folder" in wb.status_text and "api_token" not in wb.status_text


def test_overwriting_a_packaged_sequence_needs_confirmation(workbench, tmp_path, monkeypatch):
    wb, files = workbench, workbench.editor.files
    packaged = tmp_path / "environments"                   # a source checkout as the work folder
    (packaged / "sequences").mkdir(parents=True)
    target = packaged / "sequences" / "g1_knee_knocker.seq.toml"
    target.write_text(KNEE_KNOCKER.read_text())
    target.chmod(0o644)
    monkeypatch.setattr(files, "workspace", Workspace(workdir=tmp_path.resolve(), packaged=(packaged.resolve(),)))
    edited = seqfile.set_duration(wb.session.sequence, 0, 2.75)
    monkeypatch.setattr(wb.session, "sequence", edited)
    files.path.value = "environments/sequences/g1_knee_knocker.seq.toml"
    press(files.save_button)
    assert "confirm" in wb.status_text and target.read_text() == KNEE_KNOCKER.read_text()
    press(files.cancel_overwrite_button)
    assert wb.status_text == "save cancelled" and files.confirm_dialog is None
    assert target.read_text() == KNEE_KNOCKER.read_text()
    press(files.save_button)
    press(files.overwrite_button)
    assert wb.status_text.startswith("saved") and parse_sequence(target).segments[0].duration == 2.75
    assert "# 1: left hand" in target.read_text() and (target.stat().st_mode & 0o777) == 0o644


def buttons(wb) -> list[tuple[str, object]]:
    """Every button of the workbench's panels, by attribute name."""
    found = []
    for owner in (wb, wb.dynamics, wb.editor, wb.editor.files):
        for name, value in vars(owner).items():
            if isinstance(value, viser.GuiButtonHandle):
                found.append((f"{type(owner).__name__}.{name}", value))
    return found


def clicked_method(button) -> tuple[object, str]:
    """The panel object and the name of the method a button's click callback calls."""
    (callback,) = button._impl.update_cb
    owner = next(cell.cell_contents for cell in callback.__closure__ if not callable(cell.cell_contents))
    (name,) = [n for n in callback.__code__.co_names if n.startswith("on_")]
    return owner, name


def test_every_button_reports_its_errors_in_the_status(workbench, monkeypatch):
    """Each button's callback is guarded on its own panel, and an exception in it reaches the status
    line (Workbench buttons too: they have no `wb`)."""
    wb = workbench
    found = buttons(wb)
    assert {"Workbench.json_button", "Workbench.rerun_button", "DynamicsPanel.run_button", "Editor.add_button", "FilesPanel.save_button"} <= {n for n, _ in found}
    for label, button in found:
        owner, name = clicked_method(button)
        assert hasattr(getattr(type(owner), name), "__wrapped__"), f"{label} calls {name}, which is not guarded"

        def failing(self, *args, **kwargs):
            raise RuntimeError(f"boom in {label}")

        failing.__name__ = name
        from workbench.guard import guarded

        with monkeypatch.context() as patch:
            patch.setattr(type(owner), name, guarded(failing))
            wb.set_status("ready")
            press(button)
        assert is_error(wb) and f"boom in {label}" in wb.status_text, label


def test_export_of_an_infeasible_plan_says_why(workbench, monkeypatch):
    wb = workbench
    monkeypatch.setattr(wb.session, "result", replace(wb.session.result, plan=None))
    wb.set_status("ready")
    press(wb.json_button)
    assert is_error(wb) and "download json:" in wb.status_text and "no plan to export" in wb.status_text


def test_plan_json_download(workbench):
    wb = workbench
    press(wb.json_button)
    name, content = wb.last_download
    import json

    data = json.loads(content)
    assert name.endswith(".plan.json") and data["version"] == 1
    assert set(data["kinematic"]["frames"]) == set(wb.session.result.plan.trajectories)
    assert tomllib.loads(seqfile.sequence_to_toml(wb.session.sequence))["segments"] == data["sequence"]["segments"]


def test_a_failing_workbench_callback_reports_in_the_status_line(workbench, monkeypatch):
    """The workbench's own guarded callbacks (not only the editor's) show their errors."""
    def full_disk(*_):
        raise OSError("no space left on device")

    monkeypatch.setattr(app.export, "plan_json", full_disk)
    press(workbench.json_button)
    assert "download json" in workbench.status_text and "no space left" in workbench.status_text


# ----------------------------------------------------------------------------------------------
# Dynamic job (spawned worker process, test doubles)


def test_dynamic_job_runs_in_the_background_and_plays_back(workbench):
    wb = workbench
    press(wb.dynamics.run_button)
    assert wb.dynamics.run_button.disabled
    started = time.perf_counter()
    wb.time_slider.value = 1.0          # the GUI keeps answering while the job runs
    assert time.perf_counter() - started < 0.25
    state = wb.dynamics.job.wait(60.0)
    assert state.status == "done", state.error
    assert state.history and state.history[-1][0] == 5
    assert isinstance(state.result, DynamicPlan) and wb.dynamics.result is state.result
    assert wb.source.value == "dynamic result" and len(wb.dynamics.result.q) == 11
    assert "done" in wb.dynamics.job_status.content
    assert not wb.dynamics.run_button.disabled
    assert len(wb.dynamics.plots.forces.data) == 5                  # t + (normal, margin) for LF and RF
    assert np.max(wb.dynamics.plots.torques.data[1]) == pytest.approx(0.2)
    wb.source.value = "kinematic guide"


def test_simulate_runs_on_the_current_dynamic_result_and_goes_stale_after_an_edit(workbench):
    """Simulate (a stand-in target in a real worker process) runs on the current dynamic result: its
    verdict reaches the status, the ghost follows the time slider with the simulated motion; an
    edit makes it stale (grey ghost, STALE text) and Simulate waits for a new dynamic result."""
    from workbench.scene_view import GHOST_COLOR, GHOST_STALE_COLOR, interpolate_configuration

    wb = workbench
    wb.simulation.target = "dynamic_standin:quick_simulation"
    press(wb.dynamics.run_button)
    assert wb.dynamics.job.wait(60.0).status == "done"
    assert not wb.simulation.run_button.disabled
    press(wb.simulation.run_button)
    state = wb.simulation.job.wait(120.0)
    assert state.status == "done", state.error
    dynamic = wb.dynamics.result
    assert wb.simulation.source is dynamic and not wb.simulation.stale
    assert f"fell at t = {0.5 * dynamic.t[-1]:.2f} s" in wb.status_text and "DID NOT CROSS" in wb.simulation.text.content
    plots = wb.simulation.plots   # the job's series crossed the worker's JSON: tracking in cm, forces measured and planned
    assert plots.tracking.visible and [s["label"] for s in plots.tracking.series] == ["t (s)", "T", "LF"]
    assert np.allclose(plots.tracking.data[1], 1.0 * dynamic.t / dynamic.t[-1]) and np.allclose(plots.tracking.data[0], dynamic.t)
    assert [s["label"] for s in plots.forces.series] == ["t (s)", "LF MuJoCo", "LF plan"] and "dash" in plots.forces.series[2]
    assert np.allclose(plots.forces.data[1], 150.0) and np.allclose(plots.forces.data[2], 160.0)
    wb.time_slider.value = 2.0
    ghost = wb.view.ghost_view
    assert ghost is not None and ghost.color == GHOST_COLOR
    assert np.allclose(ghost.q, interpolate_configuration(wb.session.robot.model, dynamic.t, dynamic.q, 2.0))
    assert ghost.handles[1].opacity == pytest.approx(0.35)
    target = np.array(wb.editor.targets["LH"].value)
    wb.editor.targets["LH"].value = tuple(target + [0.0, 0.0, 0.01])
    settle(wb)
    assert wb.simulation.stale and "STALE" in wb.simulation.text.content
    assert wb.view.ghost_view.color == GHOST_STALE_COLOR and wb.simulation.run_button.disabled
    wb.editor.targets["LH"].value = tuple(target)
    settle(wb)
    wb.source.value = "kinematic guide"


def started_slow_job(wb) -> DynamicJob:
    """A job of the stand-in that iterates every 50 ms, on the workbench's plan, once it iterates."""
    job = DynamicJob(JobRequest.for_plan(wb.session.result.plan), target="dynamic_standin:slow_plan")
    job.start()
    deadline = time.monotonic() + 60.0
    while not job.state.history and time.monotonic() < deadline:
        time.sleep(0.05)
    assert job.state.history, job.state.error
    return job


def test_the_job_gets_the_plan_the_gui_holds(workbench):
    """The request carries the session's kinematic plan as a plan document; the child rebuilds that
    plan from it (no re-planning) with the same curves."""
    plan = workbench.session.result.plan
    request = JobRequest.for_plan(plan, robot_path=None)
    assert request.plan["kinematic"]["frames"]["LH"] == plan_to_dict(plan)["kinematic"]["frames"]["LH"]
    rebuilt = load_plan(request.plan, request.where).plan
    times = np.linspace(0.0, plan.duration, 50)
    for frame, trajectory in plan.trajectories.items():
        assert np.array_equal(rebuilt.trajectories[frame].position(times), trajectory.position(times)), frame


def test_dynamic_job_cancel_within_one_second(workbench):
    job = started_slow_job(workbench)
    started = time.perf_counter()
    job.cancel()
    assert time.perf_counter() - started <= 1.0
    assert job.state.status == "cancelled"
    assert not job._process.is_alive()


def test_a_killed_worker_is_reported(workbench):
    job = started_slow_job(workbench)
    os.kill(job._process.pid, signal.SIGKILL)
    state = job.wait(10.0)
    assert state.status == "failed" and "killed by signal 9 (SIGKILL)" in state.error, state.error


@pytest.mark.parametrize("target, text", [("dynamic_standin:crashing_plan", "stand-in solver exploded"),
                                          ("dynamic_standin:dying_plan", "exited with code 3")])
def test_crashed_dynamic_job_reports_and_server_survives(workbench, target, text):
    wb = workbench
    wb.dynamics.target = target
    try:
        press(wb.dynamics.run_button)
        state = wb.dynamics.job.wait(60.0)
        assert state.status == "failed" and text in state.error
        assert "failed" in wb.dynamics.job_status.content
        assert not wb.dynamics.run_button.disabled
        wb.editor.duration.value = 3.1          # the workbench still plans
        settle(wb)
        assert wb.session.result.ok
    finally:
        wb.dynamics.target = "dynamic_standin:quick_plan"
        wb.editor.duration.value = 3.0
        settle(wb)


def test_html_recording_is_self_contained(workbench):
    """The recording embeds the viser client and the serialized scene: it opens offline."""
    wb = workbench
    started = time.perf_counter()
    press(wb.html_button)
    elapsed = time.perf_counter() - started
    name, content = wb.last_download
    html = content.decode("utf-8")
    assert name.endswith(".html") and html.lstrip().lower().startswith("<!doctype html")
    assert "window.__VISER_EMBED_DATA__=" in html
    remote = re.findall(r'(?:src|href)="(https?://[^"]+)"', html)
    assert not remote, f"the page loads {remote[:3]} from the network"
    payload = html.split('window.__VISER_EMBED_DATA__="', 1)[1].split('"', 1)[0]
    assert len(base64.b64decode(payload)) > 100_000     # robot meshes, obstacles, regions, frames
    assert not wb.html_button.disabled and elapsed < 120.0


def test_friction_margin_uses_the_touched_surface_normal():
    """A hand on a jamb (normal along +y): pushing along the normal has margin μ|f|, a force
    along the wall with the same size has a negative margin; outside the span there is none."""
    jamb = ContactSpan("LH", 0.5, 2.0, "jamb", (0.0, 0.3, 1.0), (0.0, 1.0, 0.0), 0.5)
    forces = {"LH": np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 0.0, 10.0]])}
    labels, (t, normal, margin) = force_series(np.array([0.0, 1.0, 2.0]), forces, [jamb])
    assert labels == ["LH normal", "LH margin"]
    assert normal.tolist() == pytest.approx([0.0, 10.0, 0.0])
    assert margin.tolist() == pytest.approx([0.0, 5.0, -10.0])


def test_pickers_switch_sequence_environment_and_robot():
    """The packaged-sequence, environment and robot pickers reload what changed and re-plan."""
    session = Session.open(str(KNEE_KNOCKER))
    server = viser.ViserServer(host="127.0.0.1", port=0)
    wb = build_app(server, session, dynamic_target="dynamic_standin:quick_plan")
    try:
        session.wait_for(0, PLAN_TIMEOUT_S)
        editor = wb.editor.files
        editor.sequence_dropdown.value = "g1_high_step_rail"
        result = session.wait_for(session.generation, PLAN_TIMEOUT_S)
        assert result.ok, result.message
        assert result.plan.environment == "high_step_rail" and session.scene.name == "high_step_rail"
        assert Path(session.sequence.path).name == "g1_high_step_rail.seq.toml"

        editor.robot_dropdown.value = "talos"
        result = session.wait_for(session.generation, PLAN_TIMEOUT_S)
        assert session.robot.name == "talos" and result.sequence.robot.endswith("talos")
        assert result.ok or result.error is not None    # a G1 sequence on Talos may not fit; it must say why
        assert (result.plan is None) == (result.error is not None)

        editor.env_dropdown.value = "knee_knocker"
        result = session.wait_for(session.generation, PLAN_TIMEOUT_S)
        assert session.scene.name == "knee_knocker" and result.sequence.environment.endswith("knee_knocker")
    finally:
        wb.close()
        server.stop()
