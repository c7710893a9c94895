"""The Dynamics panel and stale results, headless: the summary and the full report are short, rounded
text with no Python repr; an edit after a dynamic run marks the result stale in the summary, the
status, the pose picker and the export, and the export then holds the kinematic plan only.
Dynamic jobs are the stand-in (tests/dynamic_standin.py:quick_plan) in a real worker process."""

from __future__ import annotations

import json
import re
from types import MappingProxyType

import numpy as np
import pytest

viser = pytest.importorskip("viser")

from planner_core.dynamic.result import FrameTracking  # noqa: E402
from workbench.dynamic_summary import report_markdown, summary_markdown  # noqa: E402

from test_workbench import KNEE_KNOCKER, press, settle, workbench  # noqa: E402,F401

#: What a Python repr leaks into text: dict/set braces, quoted keys, mapping proxies, long floats.
REPR = re.compile(r"[{}]|'\w+':|MappingProxyType|FrameTracking\(|\d\.\d{5,}")


def report_with_figures():
    from dynamic_standin import standing_plan
    from planner_core.robot import load_robot
    from planner_core.scene import load_scene
    from planner_core.sequence import load_sequence
    from planner_core.kinematic import plan_kinematic

    robot, scene = load_robot("g1"), load_scene("knee_knocker")
    kin = plan_kinematic(scene, robot, load_sequence(KNEE_KNOCKER, scene, robot))
    report = standing_plan(kin, robot, scene, "converged", 35).report
    ratios = {name: 0.1 + 0.8 * k / len(robot.joint_names) + 1e-9 * np.pi for k, name in enumerate(robot.joint_names)}
    return type(report)(**{**{f: getattr(report, f) for f in report.__dataclass_fields__},
                           "torque_ratio": MappingProxyType(ratios), "max_torque_ratio": max(ratios.values()),
                           "tracking": MappingProxyType({"LF": FrameTracking(0.0123456789, 0.04, "contact")}),
                           "target_errors": ((2, "LF", 0.0123456), (4, "RH", 0.002)), "min_clearance_pair": "left_ankle/sill"})


def test_summary_and_report_are_rounded_text():
    report = report_with_figures()
    summary = summary_markdown(report, wall_s=9.87654)
    assert not REPR.search(summary), summary
    assert "35 iterations" in summary and "9.9 s" in summary and "1.2 cm (LF)" in summary
    worst = max(report.torque_ratio, key=report.torque_ratio.get)
    assert f"{report.max_torque_ratio:.2g} ({worst})" in summary and "(left_ankle/sill)" in summary
    full = report_markdown(report)
    assert not REPR.search(full), full
    assert "segment 3 LF 1.2 cm" in full          # 1-based segments, like the GUI
    assert full.count("\n") == len(report.__dataclass_fields__) + 1   # one row per field


def test_an_edit_marks_the_dynamic_result_stale_everywhere(workbench):
    wb = workbench
    wb.dynamics.target = "dynamic_standin:quick_plan"
    settle(wb)
    press(wb.dynamics.run_button)
    state = wb.dynamics.job.wait(60.0)
    assert state.status == "done", state.error
    assert not wb.dynamics.stale and wb.source.value == "dynamic result" and wb.rerun_button.disabled
    press(wb.json_button)
    assert "dynamic" in json.loads(wb.last_download[1])
    assert "and its dynamic result" in wb.export_note.content

    wb.editor.segment_dropdown.value = "1"
    target = np.asarray(wb.editor.targets["T"].value)
    wb.editor.targets["T"].value = tuple(target + [0.02, 0.0, 0.0])
    settle(wb)
    assert wb.dynamics.stale
    assert "STALE" in wb.dynamics.job_status.content and "stale" in wb.status_text
    assert wb.source.options[1] == "dynamic result (stale)" and wb.source.value == "kinematic guide"
    assert "kinematic plan only" in wb.export_note.content and not wb.rerun_button.disabled
    press(wb.json_button)
    document = json.loads(wb.last_download[1])
    assert "dynamic" not in document and "KINEMATIC ONLY" in wb.status_text
    assert np.isclose(document["sequence"]["segments"][0]["motion"]["T"][0], target[0] + 0.02)

    press(wb.rerun_button)            # re-run from the export tab: fresh again
    assert wb.dynamics.job.wait(60.0).status == "done"
    assert not wb.dynamics.stale and wb.source.options[1] == "dynamic result"
    press(wb.json_button)
    assert "dynamic" in json.loads(wb.last_download[1])


def test_the_spare_worker_waits_out_the_first_page_load(tmp_path):
    """The first plan schedules the spare worker PREWARM_DELAY_S later (not at once: its imports would
    share the cores with the page opening at the URL); closing the workbench cancels a scheduled one."""
    from workbench.app import build_app
    from workbench.dynamics_panel import PREWARM_DELAY_S
    from workbench.files import Workspace
    from workbench.session import Session

    session = Session.open(str(KNEE_KNOCKER))
    server = viser.ViserServer(host="127.0.0.1", port=0)
    wb = build_app(server, session, dynamic_target="dynamic_standin:quick_plan", workspace=Workspace.at(tmp_path))
    try:
        settle(wb)
        assert PREWARM_DELAY_S >= 5.0
        assert wb.dynamics.spare is None and wb.dynamics._prewarm_timer.is_alive()
        wb.dynamics.schedule_prewarm(0.0)
        wb.dynamics._prewarm_timer.join(30.0)
        assert wb.dynamics.spare is not None and wb.dynamics.spare.ready.wait(60.0)
        wb.dynamics.spare.stop()
        wb.dynamics.spare = None
        wb.dynamics.schedule_prewarm()
    finally:
        wb.close()
        server.stop()
    timer = wb.dynamics._prewarm_timer
    assert timer.finished.is_set() and wb.dynamics.spare is None
