"""Drawing into the viser scene: obstacles, surfaces, IRIS regions, reach polytopes, Bézier
trajectories with region-change knots, targets and seeds, the robot and the simulated robot
(workbench.robot_view). Reads planner_core results; plans
nothing. Every batch of updates runs inside `server.atomic()`.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import viser

from planner_core.bezier import bernstein
from planner_core.frames import FRAMES
from planner_core.kinematic import KinematicPlan
from planner_core.robot import Robot
from planner_core.scene import Scene
from planner_core.sequence import MotionSequence

from .colors import ERROR_COLOR, FRAME_COLORS, OBSTACLE_COLOR, REGION_COLOR, SURFACE_COLOR
from .region_view import RegionView
from .robot_view import RobotView, interpolate_configuration  # noqa: F401 (interpolate_configuration: app, tests)

SURFACE_HALF_SIZE = 0.3   # m, drawn extent of a contact surface patch
SAMPLES_PER_SECOND = 40   # trajectory polyline density
MARKER_RADIUS = 0.02      # m
AUTO_SEED_SIZE_M = 0.03
GHOST_COLOR, GHOST_STALE_COLOR, GHOST_OPACITY = (40, 120, 255), (150, 150, 150), 0.35   # the simulated robot


def surface_patch(point: np.ndarray, normal: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """A square of side 2·half in the plane (point, normal), lifted 1 mm along the normal."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    centre = point + 1e-3 * normal
    vertices = np.array([centre + half * (su * u + sv * v) for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return vertices, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)


def dashed_segments(start: np.ndarray, goal: np.ndarray, dash: float = 0.05) -> np.ndarray:
    """(n, 2, 3) segments of a dashed line start → goal: dashes and gaps of `dash` m."""
    count = max(1, int(np.linalg.norm(goal - start) / (2 * dash)))
    s = np.linspace(0.0, 1.0, 2 * count + 1)[:-1].reshape(-1, 2)
    return (start + s[..., None] * (goal - start)).astype(np.float32)


LINE_M, HIGHLIGHT_LINE_M = 0.006, 0.014   # trajectory polyline thickness (world m)


def trajectory_color(frame: str, highlighted: bool) -> tuple:
    return ERROR_COLOR if highlighted else FRAME_COLORS[frame]


def trajectory_thickness(highlighted: bool) -> float:
    return HIGHLIGHT_LINE_M if highlighted else LINE_M


def trajectory_key(trajectory) -> tuple:
    """What a frame's drawing depends on: its pieces' times, regions and control points."""
    return tuple((p.t0, p.t1, p.region, p.control_points.tobytes()) for p in trajectory.pieces)


@lru_cache(maxsize=32)
def _sample_basis(degree: int, count: int) -> np.ndarray:
    basis = bernstein(degree, np.linspace(0.0, 1.0, count))
    basis.setflags(write=False)
    return basis


def trajectory_polyline(trajectory, samples_per_second: float = SAMPLES_PER_SECOND) -> np.ndarray:
    """(n, 3) points along the trajectory, each piece sampled evenly from its start to its end (one
    cached basis matrix per degree and count: no per-sample piece lookup)."""
    chunks = []
    for k, piece in enumerate(trajectory.pieces):
        count = max(2, int(np.ceil(samples_per_second * piece.duration)) + 1)
        points = _sample_basis(len(piece.control_points) - 1, count) @ piece.control_points
        chunks.append(points if k == 0 else points[1:])   # a piece starts where the last ended
    return np.concatenate(chunks)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(n, 3) points → (n-1, 2, 3) segments for add_line_segments."""
    return np.stack([points[:-1], points[1:]], axis=1)


# ----------------------------------------------------------------------------------------------
# Scene, plan, seeds


@dataclass
class SceneView:
    """Every scene node the workbench draws, by name. One per server (shared by all tabs)."""

    server: viser.ViserServer
    plan: KinematicPlan | None = None
    robot_view: RobotView | None = None
    ghost_view: RobotView | None = None     # the simulated robot (translucent), once a simulation is done
    regions: RegionView = None      # made in __post_init__
    trajectory_handles: dict[str, object] = field(default_factory=dict)
    trajectory_keys: dict[str, tuple] = field(default_factory=dict)   # what each drawn polyline shows
    knot_handles: dict[str, object] = field(default_factory=dict)
    marker_handles: dict[str, object] = field(default_factory=dict)
    seed_handles: dict[int, object] = field(default_factory=dict)
    seed_region_handles: dict[int, object] = field(default_factory=dict)
    auto_seed_handles: list = field(default_factory=list)
    auto_seed_key: tuple = ()
    on_auto_seed_click: object = None      # Callable[[PlannedSeed], None]: a click on an automatic seed
    target_handles: dict = field(default_factory=dict)
    reach_handle: object = None
    failed_leg_handles: list = field(default_factory=list)
    reach_polytopes: dict | None = None
    highlighted_frames: set = field(default_factory=set)
    time: float = 0.0              # s, of the latest show_time
    draw_count: int = 0            # completed plan draws (tests/bench watch it)
    last_draw_at: float = 0.0      # perf_counter when the latest trajectory was sent
    lock: threading.RLock = field(default_factory=threading.RLock)

    def __post_init__(self) -> None:
        self.regions = RegionView(self.server)

    # -- static scene -------------------------------------------------------------------------
    def draw_environment(self, scene: Scene) -> None:
        server = self.server
        with self.lock, server.atomic():
            server.scene.add_frame("/environment", show_axes=False)
            for obstacle in scene.obstacles:
                vertices, faces = obstacle.polytope.faces()
                server.scene.add_mesh_simple(
                    f"/environment/obstacles/{obstacle.name}", vertices, faces, color=OBSTACLE_COLOR, flat_shading=True
                )
            for surface in scene.surfaces:
                vertices, faces = surface_patch(surface.point, surface.normal, SURFACE_HALF_SIZE)
                server.scene.add_mesh_simple(
                    f"/environment/surfaces/{surface.name}", vertices, faces, color=SURFACE_COLOR, opacity=0.35, side="double"
                )

    def clear_environment(self) -> None:
        with self.lock:
            self.server.scene.remove_by_name("/environment")  # the frame and every obstacle/surface under it

    def set_robot(self, robot: Robot) -> None:
        with self.lock:
            if self.robot_view is not None:
                self.robot_view.remove()
            self.robot_view = RobotView(self.server, robot)

    def show_ghost(self, robot: Robot | None, q: np.ndarray | None = None, stale: bool = False) -> None:
        """The simulated robot at configuration q, translucent, grey when `stale` (robot None: remove it)."""
        with self.lock:
            if robot is None or q is None:
                if self.ghost_view is not None:
                    self.ghost_view.remove()
                    self.ghost_view = None
                return
            if self.ghost_view is None or self.ghost_view.robot is not robot:
                if self.ghost_view is not None:
                    self.ghost_view.remove()
                self.ghost_view = RobotView(self.server, robot, root="/simulated_robot", color=GHOST_COLOR, opacity=GHOST_OPACITY)
            color = GHOST_STALE_COLOR if stale else GHOST_COLOR
            if self.ghost_view.color != color:
                self.ghost_view.set_color(color)
                self.ghost_view.color = color
            self.ghost_view.pose(q)

    # -- plan ---------------------------------------------------------------------------------
    def draw_plan(self, plan: KinematicPlan, sequence: MotionSequence, highlight: set[str] = frozenset()) -> None:
        """Regions per frame, trajectories, region-change knots and targets of `plan`. A warm re-plan
        changes some frames only: an unchanged trajectory sends nothing, a changed one updates its
        nodes' points (no new nodes)."""
        import time

        server = self.server
        with self.lock, server.atomic():
            self.plan = plan
            self.regions.draw(plan)
            duration = plan.duration
            for frame in FRAMES:
                self._draw_trajectory(frame, plan.trajectories[frame], duration)
            self._style_trajectories(set(highlight))
            self._draw_targets(plan, sequence, highlight)
            self._draw_auto_seeds(plan)
            self.draw_count += 1
            self.last_draw_at = time.perf_counter()

    def _draw_trajectory(self, frame: str, trajectory, duration: float) -> None:
        """The frame's polyline and its region-change knots, if the trajectory changed."""
        key = (duration, trajectory_key(trajectory))
        if self.trajectory_keys.get(frame) == key:
            return
        self.trajectory_keys[frame] = key
        segments = polyline_segments(trajectory_polyline(trajectory)).astype(np.float32)
        handle = self.trajectory_handles.get(frame)
        if handle is not None and handle.points.shape == segments.shape:
            handle.points = segments
        else:
            highlighted = frame in self.highlighted_frames
            self.trajectory_handles[frame] = self.server.scene.add_line_segments(
                f"/trajectories/{frame}", segments, colors=trajectory_color(frame, highlighted),
                thickness=trajectory_thickness(highlighted))
        knots = [piece.t0 for previous, piece in zip(trajectory.pieces, trajectory.pieces[1:]) if piece.region != previous.region]
        points = trajectory.position(knots).astype(np.float32) if knots else None
        handle = self.knot_handles.get(frame)
        if points is None:
            if handle is not None:
                self.knot_handles.pop(frame).remove()
        elif handle is not None and handle.points.shape == points.shape:
            handle.points = points
        else:
            self.knot_handles[frame] = self.server.scene.add_point_cloud(
                f"/knots/{frame}", points, colors=FRAME_COLORS[frame], point_size=0.035, point_shape="diamond")

    def _style_trajectories(self, highlight: set[str]) -> None:
        """Red and thicker for the named frames, their own colour for the others (only changes sent)."""
        for frame, handle in self.trajectory_handles.items():
            highlighted = frame in highlight
            if highlighted != (frame in self.highlighted_frames) or handle.thickness != trajectory_thickness(highlighted):
                handle.colors = np.asarray(trajectory_color(frame, highlighted), dtype=np.uint8)
                handle.thickness = trajectory_thickness(highlighted)
        self.highlighted_frames = set(highlight)

    def _draw_auto_seeds(self, plan: KinematicPlan) -> None:
        """The seeds the planner placed itself: small cubes in their frame's colour (the seeds of the
        Seeds tab are spheres); a click hands the seed to `on_auto_seed_click` (it becomes a user seed)."""
        auto = [s for s in plan.seeds if s.origin == "auto"]
        key = (tuple(s.frame for s in auto), np.round([s.point for s in auto], 6).tobytes())
        if key == self.auto_seed_key:     # a warm re-plan mostly keeps them: send nothing
            return
        self.auto_seed_key = key
        for handle in self.auto_seed_handles:
            handle.remove()
        self.auto_seed_handles = []
        for k, seed in enumerate(auto):
            handle = self.server.scene.add_box(f"/auto_seeds/{k}", dimensions=(AUTO_SEED_SIZE_M,) * 3,
                                               color=FRAME_COLORS[seed.frame], position=np.asarray(seed.point))
            handle.on_click(lambda _event, seed=seed: self.on_auto_seed_click and self.on_auto_seed_click(seed))
            self.auto_seed_handles.append(handle)

    def _draw_targets(self, plan: KinematicPlan, sequence: MotionSequence, highlight) -> None:
        """One small cube per planned target; kept and moved across re-plans (only changes are sent)."""
        wanted = {f"/targets/{j}/{frame}": (frame, np.asarray(target, dtype=float))
                  for j, targets in enumerate(plan.planned.targets) for frame, target in targets.items()}
        for name in [n for n in self.target_handles if n not in wanted]:
            self.target_handles.pop(name).remove()
        for name, (frame, target) in wanted.items():
            color = ERROR_COLOR if frame in highlight else FRAME_COLORS[frame]
            handle = self.target_handles.get(name)
            if handle is None:
                self.target_handles[name] = self.server.scene.add_box(name, dimensions=(0.03, 0.03, 0.03), color=color, position=target)
                continue
            if np.abs(np.asarray(handle.position) - target).max() > 1e-9:   # cheaper than np.allclose
                handle.position = target
            if tuple(handle.color) != tuple(color):
                handle.color = color

    def highlight_error(self, frames: set[str]) -> None:
        """Mark the named frames' trajectories red (the last good plan stays drawn)."""
        with self.lock, self.server.atomic():
            self._style_trajectories(set(frames))

    def draw_failed_leg(self, frame: str | None, start=None, goal=None, narrowest=None) -> None:
        """A leg whose region path failed: a dashed line from where the frame starts to its target and,
        when the planner found one, a sphere at the passage's narrowest point (None: remove them)."""
        with self.lock:
            for handle in self.failed_leg_handles:
                handle.remove()
            self.failed_leg_handles = []
            if frame is None:
                return
            self.failed_leg_handles.append(self.server.scene.add_line_segments(
                "/failed_leg", dashed_segments(np.asarray(start, float), np.asarray(goal, float)), colors=ERROR_COLOR,
                thickness=0.012))
            if narrowest is not None:
                self.failed_leg_handles.append(self.server.scene.add_icosphere(
                    "/failed_leg_narrowest", radius=0.03, color=ERROR_COLOR, position=tuple(float(v) for v in narrowest)))

    @property
    def failed_leg_handle(self):
        """The failed leg's dashed line, or None."""
        return self.failed_leg_handles[0] if self.failed_leg_handles else None

    def set_region_visible(self, frame: str, visible: bool) -> None:
        with self.lock, self.server.atomic():
            self.regions.set_visible(frame, visible)
            if self.plan is not None:
                self.regions.highlight(self.plan, self.time)

    # -- time ---------------------------------------------------------------------------------
    def show_time(self, t: float, q: np.ndarray | None) -> None:
        """Pose the robot (q) and move the frame markers and the reach polytope to time t."""
        with self.lock, self.server.atomic():
            if self.robot_view is not None and q is not None:
                self.robot_view.pose(q)
            self.time = t
            if self.plan is None:
                return
            self.regions.highlight(self.plan, t)
            positions = {f: self.plan.trajectories[f].position([t])[0] for f in FRAMES}
            for frame, position in positions.items():
                handle = self.marker_handles.get(frame)
                if handle is None:
                    self.marker_handles[frame] = self.server.scene.add_icosphere(
                        f"/markers/{frame}", radius=MARKER_RADIUS, color=FRAME_COLORS[frame], position=position
                    )
                else:
                    handle.position = position
            if self.reach_handle is not None:
                self.reach_handle.position = positions["T"]

    def set_reach(self, frame: str | None, polytopes: dict | None, t: float) -> None:
        """Draw frame's reach polytope (relative to the torso) around the torso at time t."""
        with self.lock:
            if self.reach_handle is not None:
                self.reach_handle.remove()
                self.reach_handle = None
            if frame is None or polytopes is None or frame not in polytopes:
                return
            vertices, faces = polytopes[frame].faces()
            torso = self.plan.trajectories["T"].position([t])[0] if self.plan is not None else np.zeros(3)
            self.reach_handle = self.server.scene.add_mesh_simple(
                "/reach", vertices, faces, color=FRAME_COLORS[frame], opacity=0.25, wireframe=False,
                flat_shading=True, position=torso,
            )

    # -- seeds --------------------------------------------------------------------------------
    def draw_seeds(self, previews: dict) -> None:
        """Seed markers (red when the seed cannot grow a region) and their preview regions."""
        with self.lock, self.server.atomic():
            for index in list(self.seed_handles):
                if index not in previews:
                    self.seed_handles.pop(index).remove()
            for index in list(self.seed_region_handles):
                if index not in previews or previews[index].region is None:
                    self.seed_region_handles.pop(index).remove()
            for index, preview in previews.items():
                color = ERROR_COLOR if preview.problem else REGION_COLOR
                self.seed_handles[index] = self.server.scene.add_icosphere(
                    f"/seeds/{index}/marker", radius=0.025, color=color, position=preview.point
                )
                if preview.region is not None:
                    vertices, faces = preview.region.polytope.faces()
                    self.seed_region_handles[index] = self.server.scene.add_mesh_simple(
                        f"/seeds/{index}/region", vertices, faces, color=REGION_COLOR, opacity=0.18, flat_shading=True
                    )
