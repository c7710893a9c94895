"""GUI panels: the sequence editor (segments, roles, targets, normals, gizmos) and IRIS seeds; the
Files tab is workbench.files_panel.

Every callback only builds an edited copy of the frozen MotionSequence (workbench.seqfile) and hands
it to the session, which re-plans in its worker. Callbacks never raise into viser's thread pool:
`guarded` (workbench.guard) shows the error in the status line. When the editor writes handle values
itself (syncing the panels to the sequence) it sets `syncing`, and the callbacks ignore those updates.
The editor knows the workbench only through `PanelHost` (workbench.host).
"""

from __future__ import annotations

import threading

import numpy as np

from planner_core.frames import FOOT_OF, FRAMES
from planner_core.sequence import AUTO

from . import seqfile
from .colors import frame_legend
from .files import Workspace
from .files_panel import FilesPanel
from .guard import guarded
from .host import PanelHost
from .session import Session

#: Target gizmos: this fraction of the IRIS domain's diagonal, within [GIZMO_MIN_M, GIZMO_MAX_M].
GIZMO_FRACTION, GIZMO_MIN_M, GIZMO_MAX_M = 0.08, 0.25, 0.6


#: Target fields keep millimetres (a 1 cm step rounded typed values such as 0.355 to 0.35).
TARGET_STEP_M = 0.001


def segment_label(index: int, flagged: bool = False) -> str:
    return f"{index + 1}" + (" ⚠" if flagged else "")


def moving_frames(segment) -> set[str]:
    """The frames given a target (or an automatic foothold) in `segment`: their folders open."""
    return set(segment.motion)


def folder_label(frame: str, flagged: bool = False) -> str:
    return f"Frame {frame}" + (" ⚠" if flagged else "")


class Editor:
    """The Sequence and Seeds tabs (and the Files tab's panel; the workbench adds its Export folder)."""

    def __init__(self, wb: PanelHost, tabs, workspace: Workspace):
        self.wb = wb
        self.server = wb.server
        self.syncing = 0
        self.segment = 0
        self.seed = 0
        self.lock = threading.RLock()
        self.flagged_segments: set[int] = set()
        self.flagged_frames: set[str] = set()
        self.gizmos: dict[str, object] = {}
        self.seed_gizmos: dict[int, object] = {}
        gui = self.server.gui
        with tabs.add_tab("Sequence") as self.sequence_tab:
            gui.add_markdown(frame_legend())
            self.segment_dropdown = gui.add_dropdown("Segment", options=["1"], initial_value="1")
            self.segment_dropdown.on_update(lambda _: self.on_segment_selected())
            self.add_button = gui.add_button("Add segment", icon="plus")
            self.add_button.on_click(lambda _: self.on_add_segment())
            self.duplicate_button = gui.add_button("Duplicate", icon="copy")
            self.duplicate_button.on_click(lambda _: self.on_duplicate_segment())
            self.delete_button = gui.add_button("Delete", icon="trash", color="red")
            self.delete_button.on_click(lambda _: self.on_delete_segment())
            self.up_button = gui.add_button("Move earlier", icon="arrow-up")
            self.up_button.on_click(lambda _: self.on_move_segment(-1))
            self.down_button = gui.add_button("Move later", icon="arrow-down")
            self.down_button.on_click(lambda _: self.on_move_segment(1))
            self.duration = gui.add_number("Duration (s)", 1.0, min=0.1, max=60.0, step=0.1)
            self.duration.on_update(lambda _: self.on_duration())
        self.roles, self.targets, self.use_normals, self.normals, self.folders = {}, {}, {}, {}, {}
        opened = moving_frames(self.session.sequence.segments[0])
        for frame in FRAMES:
            self._add_frame_folder(frame, frame in opened)
        with tabs.add_tab("Seeds"):
            self.seed_dropdown = gui.add_dropdown("Seed", options=["none"], initial_value="none")
            self.seed_dropdown.on_update(lambda _: self.on_seed_selected())
            self.seed_point = gui.add_vector3("Point (m)", (0.0, 0.0, 0.0), step=0.01)
            self.seed_point.on_update(lambda _: self.on_seed_point())
            self.add_seed_button = gui.add_button("Add seed", icon="plus")
            self.add_seed_button.on_click(lambda _: self.on_add_seed())
            self.delete_seed_button = gui.add_button("Delete seed", icon="trash", color="red")
            self.delete_seed_button.on_click(lambda _: self.on_delete_seed())
            self.seed_status = gui.add_markdown("No extra seeds.")
        with tabs.add_tab("Files") as self.files_tab:
            self.files = FilesPanel(wb, workspace, self.reset_selection)
        self.sync()

    def _add_frame_folder(self, frame: str, expanded: bool, order: float | None = None) -> None:
        """Frame `frame`'s folder (role, target, approach normal) in the Sequence tab, at `order`
        (None: after what is there). Its handles replace any earlier ones in the editor's dicts."""
        gui = self.server.gui
        with self.sequence_tab:
            self.folders[frame] = gui.add_folder(folder_label(frame, frame in self.flagged_frames), order=order,
                                                 expand_by_default=expanded)
        with self.folders[frame]:
            options = ["fixed", "motion", "free"] + ([AUTO] if frame in FOOT_OF else [])
            self.roles[frame] = gui.add_dropdown("Role", options=options, initial_value="fixed")
            self.roles[frame].on_update(lambda _, f=frame: self.on_role(f))
            self.targets[frame] = gui.add_vector3("Target (m)", (0.0, 0.0, 0.0), step=TARGET_STEP_M)
            self.targets[frame].on_update(lambda _, f=frame: self.on_target(f))
            self.use_normals[frame] = gui.add_checkbox("Approach normal", False)
            self.use_normals[frame].on_update(lambda _, f=frame: self.on_normal(f))
            self.normals[frame] = gui.add_vector3("Normal", (0.0, 0.0, 1.0), step=0.1, visible=False)
            self.normals[frame].on_update(lambda _, f=frame: self.on_normal(f))

    def open_folders(self, frames: set[str]) -> None:
        """Open the folders of `frames` and close the others. viser 1.1.1's client reads a folder's
        `expand_by_default` only when it mounts the folder (a later prop update changes nothing), so
        each folder is removed and made again, with its inputs, at its old place (`order`)."""
        with self.lock, self.server.atomic():
            for frame in FRAMES:
                order = self.folders[frame].order
                self.folders[frame].remove()      # and its inputs
                self._add_frame_folder(frame, frame in frames, order)
            self.sync()

    # -- helpers ------------------------------------------------------------------------------
    @property
    def session(self) -> Session:
        return self.wb.session

    def set_status(self, text: str, error: bool = False) -> None:
        self.wb.set_status(text, error=error)

    def reset_selection(self) -> None:
        """Select the first segment and seed (a new sequence is coming)."""
        with self.lock:
            self.segment = self.seed = 0

    def _edit(self, sequence) -> int:
        generation = self.session.edit(sequence)
        self.sync()
        return generation

    def frame_position(self, frame: str, t: float) -> np.ndarray:
        """Where the frame is at time t in the current plan (standing position without a plan)."""
        result = self.session.result
        if result is not None and result.plan is not None:
            return result.plan.trajectories[frame].position([min(t, result.plan.duration)])[0]
        return np.asarray(self.session.robot.standing_frame_positions(self.session.scene.start)[frame])

    def gizmo_scale(self) -> float:
        """Large enough to grab at the scene's scale (m)."""
        lower, upper = self.session.scene.domain_bounds
        return float(np.clip(GIZMO_FRACTION * np.linalg.norm(upper - lower), GIZMO_MIN_M, GIZMO_MAX_M))

    def add_gizmo(self, name: str, position: np.ndarray):
        """A translation gizmo drawn over the robot and the scene (no depth test)."""
        return self.server.scene.add_transform_controls(name, scale=self.gizmo_scale(), line_width=4.0, disable_rotations=True,
                                                        depth_test=False, position=position)

    def segment_end(self, index: int) -> float:
        return float(self.session.sequence.times[index + 1])

    # -- syncing the panels to the sequence ---------------------------------------------------
    def sync(self) -> None:
        """Write the current sequence into the panels (callbacks ignore these writes)."""
        with self.lock:
            self.syncing += 1
            try:
                self._sync()
            finally:
                self.syncing -= 1

    def _sync(self) -> None:
        sequence = self.session.sequence
        self.segment = min(self.segment, len(sequence.segments) - 1)
        options = [segment_label(i, i in self.flagged_segments) for i in range(len(sequence.segments))]
        self.segment_dropdown.options = options
        self.segment_dropdown.value = options[self.segment]
        segment = sequence.segments[self.segment]
        self.duration.value = float(segment.duration)
        end = self.segment_end(self.segment)
        for frame in FRAMES:
            role = segment.role(frame)
            value = segment.motion.get(frame)
            if isinstance(value, str):
                role = AUTO
            self.roles[frame].value = role
            self.roles[frame].label = ("⚠ Role" if frame in self.flagged_frames else "Role")
            label = folder_label(frame, frame in self.flagged_frames)
            if self.folders[frame].label != label:      # the mark shows on a collapsed folder too
                self.folders[frame].label = label
            target = value if (value is not None and not isinstance(value, str)) else self.frame_position(frame, end)
            self.targets[frame].value = tuple(float(v) for v in target)
            self.targets[frame].disabled = role != "motion"
            has_normal = frame in segment.normals
            self.use_normals[frame].value = has_normal
            self.use_normals[frame].disabled = role != "motion"
            if has_normal:
                self.normals[frame].value = tuple(float(v) for v in segment.normals[frame])
            self.normals[frame].disabled = not has_normal
            self.normals[frame].visible = has_normal      # shown once "Approach normal" is ticked
        self._sync_gizmos(segment)
        seeds = sequence.seeds
        seed_options = [f"seed {i + 1}" for i in range(len(seeds))] or ["none"]
        self.seed = min(self.seed, max(len(seeds) - 1, 0))
        self.seed_dropdown.options = seed_options
        self.seed_dropdown.value = seed_options[self.seed]
        if seeds:
            self.seed_point.value = tuple(float(v) for v in seeds[self.seed].point)
        self.seed_point.disabled = not seeds
        self.delete_seed_button.disabled = not seeds
        self._sync_seed_gizmos(seeds)
        self.files.sync(sequence)

    def _sync_gizmos(self, segment) -> None:
        wanted = {f: np.asarray(v, dtype=float) for f, v in segment.motion.items() if not isinstance(v, str)}
        for frame in list(self.gizmos):
            if frame not in wanted:
                self.gizmos.pop(frame).remove()
        for frame, target in wanted.items():
            gizmo = self.gizmos.get(frame)
            if gizmo is None:
                gizmo = self.add_gizmo(f"/gizmos/target_{frame}", target)
                gizmo.on_update(lambda _, f=frame: self.on_gizmo(f))
                self.gizmos[frame] = gizmo
            elif not np.allclose(gizmo.position, target):
                gizmo.position = target

    def _sync_seed_gizmos(self, seeds) -> None:
        for index in list(self.seed_gizmos):
            if index >= len(seeds):
                self.seed_gizmos.pop(index).remove()
        for index, seed in enumerate(seeds):
            gizmo = self.seed_gizmos.get(index)
            if gizmo is None:
                gizmo = self.add_gizmo(f"/gizmos/seed_{index}", np.asarray(seed.point))
                gizmo.on_update(lambda _, i=index: self.on_seed_gizmo(i))
                self.seed_gizmos[index] = gizmo
            elif not np.allclose(gizmo.position, seed.point):
                gizmo.position = np.asarray(seed.point)

    def flag(self, segments: set[int], frames: set[str]) -> None:
        """Mark the segments and frames an infeasibility names (cleared with empty sets)."""
        if segments == self.flagged_segments and frames == self.flagged_frames:
            return
        self.flagged_segments, self.flagged_frames = set(segments), set(frames)
        self.sync()

    def show_seed_status(self, previews) -> None:
        lines = []
        for index, preview in sorted(previews.items()):
            if preview.problem:
                lines.append(f"- <span style='color:#dc1e1e'>seed {index + 1}: {preview.problem}</span>")
            else:
                lines.append(f"- seed {index + 1}: region of {1e3 * preview.region.volume:.0f} L")
        self.seed_status.content = "\n".join(lines) if lines else "No extra seeds."

    # -- segment callbacks --------------------------------------------------------------------
    @guarded
    def on_segment_selected(self) -> None:
        with self.lock:
            self.segment = self.segment_dropdown.options.index(self.segment_dropdown.value)
            self.open_folders(moving_frames(self.session.sequence.segments[self.segment]))
        times = self.session.sequence.times     # show the segment: the time cursor at its middle
        self.wb.seek(0.5 * float(times[self.segment] + times[self.segment + 1]))

    @guarded
    def on_add_segment(self) -> None:
        with self.lock:
            self.segment += 1
            self._edit(seqfile.add_segment(self.session.sequence, self.segment - 1))

    @guarded
    def on_duplicate_segment(self) -> None:
        with self.lock:
            sequence = seqfile.duplicate_segment(self.session.sequence, self.segment)
            self.segment += 1
            self._edit(sequence)

    @guarded
    def on_delete_segment(self) -> None:
        with self.lock:
            sequence = seqfile.delete_segment(self.session.sequence, self.segment)
            self.segment = max(0, self.segment - 1)
            self._edit(sequence)

    @guarded
    def on_move_segment(self, offset: int) -> None:
        with self.lock:
            sequence = seqfile.move_segment(self.session.sequence, self.segment, offset)
            self.segment = min(max(self.segment + offset, 0), len(sequence.segments) - 1)
            self._edit(sequence)

    @guarded
    def on_duration(self) -> None:
        with self.lock:
            value = float(self.duration.value)
            if value != self.session.sequence.segments[self.segment].duration:
                self._edit(seqfile.set_duration(self.session.sequence, self.segment, value))

    @guarded
    def on_role(self, frame: str) -> None:
        with self.lock:
            role = self.roles[frame].value
            segment = self.session.sequence.segments[self.segment]
            current = AUTO if isinstance(segment.motion.get(frame), str) else segment.role(frame)
            if role == current:
                return
            target = np.asarray(self.targets[frame].value, dtype=float) if role == "motion" else None
            self._edit(seqfile.set_role(self.session.sequence, self.segment, frame, role, target))

    @guarded
    def on_target(self, frame: str) -> None:
        self.set_target(frame, np.asarray(self.targets[frame].value, dtype=float))

    def set_target(self, frame: str, target: np.ndarray) -> int | None:
        with self.lock:
            segment = self.session.sequence.segments[self.segment]
            value = segment.motion.get(frame)
            if value is None or isinstance(value, str):
                return None
            if np.allclose(value, target, rtol=0.0, atol=1e-12):
                return None
            return self._edit(seqfile.set_target(self.session.sequence, self.segment, frame, target))

    @guarded
    def on_gizmo(self, frame: str) -> None:
        gizmo = self.gizmos.get(frame)
        if gizmo is not None:
            self.set_target(frame, np.asarray(gizmo.position, dtype=float))

    @guarded
    def on_normal(self, frame: str) -> None:
        with self.lock:
            normal = np.asarray(self.normals[frame].value, dtype=float) if self.use_normals[frame].value else None
            segment = self.session.sequence.segments[self.segment]
            old = segment.normals.get(frame)
            if (normal is None and old is None) or (normal is not None and old is not None and np.allclose(old, normal / np.linalg.norm(normal))):
                return
            self._edit(seqfile.set_normal(self.session.sequence, self.segment, frame, normal))

    # -- seeds --------------------------------------------------------------------------------
    @guarded
    def on_seed_selected(self) -> None:
        with self.lock:
            if self.seed_dropdown.value in self.seed_dropdown.options and self.seed_dropdown.value != "none":
                self.seed = self.seed_dropdown.options.index(self.seed_dropdown.value)
            self.sync()

    @guarded
    def on_add_seed(self) -> None:
        with self.lock:
            point = self.frame_position("T", self.wb.time) + np.array([0.15, 0.0, 0.0])
            self.seed = len(self.session.sequence.seeds)
            self._edit(seqfile.add_seed(self.session.sequence, point))

    @guarded
    def on_delete_seed(self) -> None:
        with self.lock:
            if not self.session.sequence.seeds:
                return
            sequence = seqfile.delete_seed(self.session.sequence, self.seed)
            self.seed = max(0, self.seed - 1)
            self._edit(sequence)

    @guarded
    def on_adopt_seed(self, seed) -> None:
        """An automatic seed (planner_core.kinematic PlannedSeed) becomes a seed of the sequence."""
        with self.lock:
            self.seed = len(self.session.sequence.seeds)
            self._edit(seqfile.add_seed(self.session.sequence, seed.point, frames=[seed.frame]))
        point = ", ".join(f"{v:.2f}" for v in seed.point)
        self.set_status(f"the automatic seed of {seed.frame} at ({point}) is now seed {self.seed + 1} of the sequence (Seeds tab)")

    def move_seed(self, index: int, point: np.ndarray) -> int | None:
        with self.lock:
            seeds = self.session.sequence.seeds
            if index >= len(seeds) or np.allclose(seeds[index].point, point, rtol=0.0, atol=1e-12):
                return None
            self.seed = index
            return self._edit(seqfile.move_seed(self.session.sequence, index, point))

    @guarded
    def on_seed_point(self) -> None:
        self.move_seed(self.seed, np.asarray(self.seed_point.value, dtype=float))

    @guarded
    def on_seed_gizmo(self, index: int) -> None:
        gizmo = self.seed_gizmos.get(index)
        if gizmo is not None:
            self.move_seed(index, np.asarray(gizmo.position, dtype=float))
