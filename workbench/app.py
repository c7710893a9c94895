"""The workbench server: one shared session drawn into one viser scene and GUI.

Every tab of the same server sees the same scene and panels (server-level viser handles), so an edit
in one tab appears in all. The parts: `Session` (inputs, latest plan, re-plan worker), `SceneView`
(drawing), `Editor` (sequence, seeds, files), `DynamicsPanel` (the dynamic job and its result).
"""

from __future__ import annotations

import threading
import time
import traceback
from pathlib import Path

import numpy as np
import viser

from planner_core.dynamic.result import DynamicPlan
from planner_core.errors import InfeasibleError
from planner_core.frames import FRAMES, REACH_FRAMES
from planner_core.reach import reach_polytopes
from planner_core.sequence import MotionSequence

from planner_core.ik import FrameFollower, guide_configuration

from . import export
from .dynamic_summary import BAD, GOOD, STALE, badge
from .dynamics_panel import DynamicsPanel
from .editor import Editor
from .files import Workspace
from .guard import guarded
from .jobs import DEFAULT_TARGET
from .scene_view import SceneView, interpolate_configuration
from .session import PlanResult, Session
from .simulate_job import TARGET as SIMULATE_TARGET
from .simulate_panel import SimulatePanel
from .sweep_panel import SweepPanel

PLAY_FPS = 20.0
KINEMATIC_POSE, DYNAMIC_POSE = "kinematic guide", "dynamic result"
STALE_NOTE = " · dynamic result **stale**: re-run dynamics"
EXPORT_NOTE_KINEMATIC = "Plan JSON: the kinematic plan (no dynamic result yet)."
EXPORT_NOTE_BOTH = "Plan JSON: the kinematic plan and its dynamic result."
EXPORT_NOTE_STALE = ("Plan JSON: the kinematic plan only. The dynamic result is **stale** (the sequence changed "
                     "since it was solved) and is left out: re-run dynamics to export both.")
#: viser's widest control panel (24 em): the six tabs fit one row in it (tests/test_browser.py).
CONTROL_WIDTH = "large"
#: Light intensities without an environment map (three.js units), chosen by eye on the screenshot.
SKY_LIGHT, SUN_LIGHT = 1.6, 1.6
#: Gauss-Newton steps per redraw of the kinematic guide's pose (each warm-started from the last).
GUIDE_IK_ITERATIONS = 6


class Workbench:
    """Server-side state shared by every connected tab."""

    def __init__(self, server: viser.ViserServer, session: Session, dynamic_target: str = DEFAULT_TARGET,
                 workspace: Workspace | None = None, simulate_target: str = SIMULATE_TARGET):
        self.server, self.session = server, session
        self.syncing = 0
        self.time = 0.0
        self.playing = False
        self.last_download: tuple[str, bytes] | None = None
        self.callback_ms: list[float] = []   # durations of time-slider callbacks (bench)
        self._stop = threading.Event()
        self._pose_lock = threading.Lock()      # one IK follower (and its pin.Data) for every caller
        self._follower: FrameFollower | None = None
        self._last_pose: np.ndarray | None = None
        self.view = SceneView(server)
        self.view.regions.on_click = self.set_status
        self.reach = self._reach()
        gui = server.gui
        gui.configure_theme(control_width=CONTROL_WIDTH)
        self.status = gui.add_markdown("Planning…")
        if session.result is not None:   # sent with the GUI, ahead of the scene (see the end of __init__)
            self.set_status(*self.plan_status(session.result, stale=False))
        tabs = gui.add_tab_group()
        self.editor = Editor(self, tabs, workspace or Workspace.at())
        self.view.on_auto_seed_click = self.editor.on_adopt_seed
        self.sweep_panel = SweepPanel(self, tabs)
        with tabs.add_tab("View"):
            self.time_slider = gui.add_slider("Time (s)", min=0.0, max=float(session.sequence.times[-1]), step=0.02, initial_value=0.0)
            self.time_slider.on_update(lambda _: self.on_time())
            self.play_button = gui.add_button("Play", icon="player-play")
            self.play_button.on_click(lambda _: self.on_play())
            self.source = gui.add_dropdown("Robot pose", options=[KINEMATIC_POSE, DYNAMIC_POSE], initial_value=KINEMATIC_POSE)
            self.source.on_update(lambda _: self.on_time())
            self.reach_dropdown = gui.add_dropdown("Reach polytope", options=["none", *REACH_FRAMES], initial_value="none")
            self.reach_dropdown.on_update(lambda _: self.on_reach())
            with gui.add_folder("Regions per frame"):
                self.region_toggles = {}
                for frame in FRAMES:
                    toggle = gui.add_checkbox(f"{frame} regions", initial_value=False)   # none until asked for
                    toggle.on_update(lambda _, f=frame: self.on_region_toggle(f))
                    self.region_toggles[frame] = toggle
        with tabs.add_tab("Dynamics"):
            self.dynamics = DynamicsPanel(self, dynamic_target, self.on_dynamic_result)
            self.simulation = SimulatePanel(self, self.on_simulated, target=simulate_target,
                                            order=self.dynamics.report_folder.order + 0.5)   # above the plots
        with self.editor.files_tab, gui.add_folder("Export"):   # downloads sit with the other files
            self.export_note = gui.add_markdown(EXPORT_NOTE_KINEMATIC)
            self.json_button = gui.add_button("Download plan JSON", icon="download")
            self.json_button.on_click(lambda event: self.on_download_json(event))
            self.rerun_button = gui.add_button("Re-run dynamics", icon="refresh", disabled=True)
            dynamics = self.dynamics
            self.rerun_button.on_click(lambda _: dynamics.on_run())
            self.html_button = gui.add_button("Download HTML recording", icon="movie")
            self.html_button.on_click(lambda event: self.on_download_html(event))
        session.plan_listeners.append(self.on_plan)
        session.seed_listeners.append(self.on_seeds)
        session.input_listeners.append(self.on_inputs_changed)
        self._player = threading.Thread(target=self._play_loop, name="mcplan-play", daemon=True)
        self._player.start()
        # A page that connects is sent the messages in the order they were made, and applies a batch
        # of GUI-only messages at once but scene messages in its render loop: the GUI and the status
        # first, then the plan, the environment and the robot's meshes.
        if session.result is not None:  # planned before we subscribed
            self.on_plan(session.result)
        server.scene.set_up_direction("+z")
        self.view.draw_environment(session.scene)
        self.view.set_robot(session.robot)
        self.show_time()

    # -- status -------------------------------------------------------------------------------
    def set_status(self, text: str, error: bool = False) -> None:
        self.status.content = (f"<span style='color:#dc1e1e'>{text}</span>" if error else text)

    @property
    def status_text(self) -> str:
        return self.status.content

    # -- plan results (worker thread) ---------------------------------------------------------
    def plan_status(self, result: PlanResult, stale: bool | None = None) -> tuple[str, bool]:
        """The status line for a plan result: (text, error); `stale` (default: the dynamics panel's)
        adds the stale-result note."""
        stale = STALE_NOTE if (self.dynamics.stale if stale is None else stale) else ""
        if result.ok:
            return f"{badge('OK', GOOD)} {result.message}{stale}", False
        return f"{badge('ERROR', BAD)} {result.message}{stale}", True

    def on_plan(self, result: PlanResult) -> None:
        if result.ok:
            self.set_status(*self.plan_status(result))
            self.view.draw_plan(result.plan, result.sequence)
            self.view.draw_failed_leg(None)
            self.editor.flag(set(), set())
            if self.dynamics.needs_spare():
                self.dynamics.schedule_prewarm()
        else:
            frames = result.violation_frames()
            self.view.highlight_error(frames)
            self.view.draw_failed_leg(*self.failed_leg(result))
            self.editor.flag(result.violation_segments(), frames)
            self.set_status(*self.plan_status(result))
        self.mark_dynamic()
        duration = float(result.sequence.times[-1])
        if abs(self.time_slider.max - duration) > 1e-9:
            self.time_slider.max = duration
        self.editor.sync()
        self.show_time()

    def failed_leg(self, result: PlanResult) -> tuple:
        """(frame, start, goal, narrowest point or None) of the leg whose region path failed, or (None,):
        the frame's position at its segment's start in the last drawn plan, and its target."""
        error = result.error
        if not isinstance(error, InfeasibleError) or error.stage != "region sequencing" or not error.violations:
            return (None,)
        violation = error.violations[0]
        segment, frame = violation.segment, violation.frame
        plan = self.view.plan
        goal = result.sequence.segments[segment].motion.get(frame) if segment is not None else None
        if plan is None or frame is None or goal is None or isinstance(goal, str):
            return (None,)
        start = plan.trajectories[frame].position([min(float(result.sequence.times[segment]), plan.duration)])[0]
        return frame, start, goal, violation.point

    def on_seeds(self, previews) -> None:
        self.view.draw_seeds(previews)
        self.editor.show_seed_status(previews)

    def on_inputs_changed(self) -> None:
        """Robot or environment replaced: redraw the static scene and the robot."""
        self.view.clear_environment()
        self.view.draw_environment(self.session.scene)
        self.view.set_robot(self.session.robot)
        self.reach = self._reach()
        self.dynamics.clear()
        self.simulation.clear()
        self.mark_dynamic()
        self.show_time()

    def switch_inputs(self, sequence: MotionSequence) -> None:
        self.set_status("loading…")
        self.session.switch_inputs(sequence)

    def _reach(self):
        try:
            return reach_polytopes(self.session.robot)
        except Exception as error:  # reach cache missing and not writable: the view works without it
            print(f"mcplan workbench: no reach polytopes ({error})")
            return None

    # -- time ---------------------------------------------------------------------------------
    def configuration_at(self, t: float) -> np.ndarray:
        dynamic = self.dynamics.result
        if self.source.value != KINEMATIC_POSE and dynamic is not None and len(dynamic.q):
            return interpolate_configuration(self.session.robot.model, dynamic.t, dynamic.q, t)
        result = self.session.result
        plan = result.plan if result is not None and result.plan is not None else self.view.plan
        robot = self.session.robot
        if plan is None:
            return robot.standing_configuration(self.session.sequence.start_in(self.session.scene))
        with self._pose_lock:
            if self._follower is None or self._follower.robot is not robot:
                self._follower = FrameFollower(robot)
                self._last_pose = None
            guess = self._last_pose if self._last_pose is not None else robot.standing_configuration(plan.sequence.start_in(self.session.scene))
            # a few warm-started Gauss-Newton steps per redraw keep GUI callbacks short
            self._last_pose = guide_configuration(self._follower, plan, t, guess, iterations=GUIDE_IK_ITERATIONS)
            return self._last_pose

    def show_time(self, t: float | None = None) -> None:
        t = self.time if t is None else t
        self.view.show_time(t, self.configuration_at(t))
        simulated = self.simulation.result
        if simulated is not None and len(simulated.q):
            q = interpolate_configuration(self.session.robot.model, simulated.t, simulated.q, t)
            self.view.show_ghost(self.session.robot, q, stale=self.simulation.stale)
        else:
            self.view.show_ghost(None)

    def seek(self, t: float) -> None:
        self.time_slider.value = round(min(max(t, 0.0), self.time_slider.max), 2)

    @guarded
    def on_time(self) -> None:
        started = time.perf_counter()
        self.time = float(self.time_slider.value)
        self.show_time()
        self.callback_ms.append(1e3 * (time.perf_counter() - started))

    @guarded
    def on_play(self) -> None:
        self.playing = not self.playing
        self.play_button.label = "Pause" if self.playing else "Play"
        self.play_button.icon = "player-pause" if self.playing else "player-play"

    def _play_loop(self) -> None:
        while not self._stop.wait(1.0 / PLAY_FPS):
            if not self.playing:
                continue
            try:
                t = self.time + 1.0 / PLAY_FPS
                if t > self.time_slider.max:
                    t = 0.0
                self.time_slider.value = round(t, 4)
            except Exception:
                traceback.print_exc()

    @guarded
    def on_reach(self) -> None:
        frame = None if self.reach_dropdown.value == "none" else self.reach_dropdown.value
        self.view.set_reach(frame, self.reach, self.time)

    @guarded
    def on_region_toggle(self, frame: str) -> None:
        self.view.set_region_visible(frame, bool(self.region_toggles[frame].value))

    # -- dynamic result -------------------------------------------------------------------------
    def on_dynamic_result(self, plan: DynamicPlan) -> None:
        """A dynamic job finished (its poll thread): play it back, say whether it is still current."""
        self.mark_dynamic()
        if len(plan.q) and not self.dynamics.stale:
            self.source.value = DYNAMIC_POSE

    def on_simulated(self, motion) -> None:
        """A simulation finished (its poll thread): draw the ghost at the current time."""
        self.show_time()

    def mark_dynamic(self) -> None:
        """Show everywhere whether the dynamic result is current: the pose picker, the summary, the
        export note and its re-run button. A stale result is never played back unless picked."""
        stale = self.dynamics.stale
        label = DYNAMIC_POSE + (" (stale)" if stale else "")
        if self.source.options[1] != label:
            picked = self.source.value != KINEMATIC_POSE
            self.source.options = [KINEMATIC_POSE, label]
            self.source.value = KINEMATIC_POSE if stale or not picked else label
        self.dynamics.refresh()
        if self.dynamics.result is None:
            self.export_note.content = EXPORT_NOTE_KINEMATIC
        else:
            self.export_note.content = EXPORT_NOTE_STALE if stale else EXPORT_NOTE_BOTH
        self.rerun_button.disabled = not stale
        self.simulation.refresh()

    # -- export -------------------------------------------------------------------------------
    def _download(self, event, name: str, content: bytes) -> None:
        self.last_download = (name, content)
        client = getattr(event, "client", None)
        (client or self.server).send_file_download(name, content)

    @guarded
    def on_download_json(self, event=None) -> None:
        result = self.session.result
        if result is None or result.plan is None:
            raise ValueError("no plan to export yet")
        name = Path(str(self.session.path or "plan")).name.replace(".seq.toml", "") + ".plan.json"
        dynamic = self.dynamics.fresh_result()
        self._download(event, name, export.plan_json(result.plan, dynamic))
        if self.dynamics.stale:
            self.set_status(f"{badge('KINEMATIC ONLY', STALE)} exported {name} without the dynamic result, which is stale "
                            "(the sequence changed since): re-run dynamics to export both")

    @guarded
    def on_download_html(self, event=None) -> None:
        self.html_button.disabled = True
        try:
            duration = float(self.session.sequence.times[-1])
            html = export.record_html(self.server, duration, self.show_time)
            self._download(event, "mcplan_recording.html", html.encode("utf-8"))
        finally:
            self.html_button.disabled = False
            self.show_time()

    def close(self) -> None:
        self._stop.set()
        self.simulation.close()
        self.dynamics.close()
        self.session.close()


def build_app(server: viser.ViserServer, session: Session, dynamic_target: str = DEFAULT_TARGET,
              workspace: Workspace | None = None, simulate_target: str = SIMULATE_TARGET) -> Workbench:
    """Populate `server` with the workbench for `session`; returns the shared state. Files open and
    save in `workspace` (default: the current directory)."""
    # three-quarter view from behind-left of the start, looking at the door
    server.initial_camera.position = (-1.6, -2.0, 1.7)
    server.initial_camera.look_at = (0.4, 0.0, 0.7)
    # No image-based lighting: under software WebGL (a browser without a GPU) preparing viser's HDRI
    # environment map kept the page busy for 13-19 s before it drew the scene, the GUI or the status
    # (docs/benchmarks.md). Instead: viser's default lights without shadows, a hemisphere light and a
    # sun from behind the start (the view's side), so that faces turned differently read differently.
    server.scene.configure_environment_map(None)
    server.scene.configure_default_lights(True, cast_shadow=False)
    server.scene.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255), ground_color=(110, 110, 120), intensity=SKY_LIGHT)
    server.scene.add_light_directional("/lights/sun", intensity=SUN_LIGHT, position=(-2.0, -3.0, 4.0))
    return Workbench(server, session, dynamic_target=dynamic_target, workspace=workspace, simulate_target=simulate_target)
