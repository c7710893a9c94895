"""The IRIS regions of a plan in the viser scene, per frame: the polytope's edges plus a faint fill,
the region that holds the frame under the time cursor filled stronger, and a click on a region
reporting its id, seed and volume. None is shown until its frame's toggle is on.

Meshes are kept across re-plans that reuse a region (the same object): a warm re-plan sends only
the new ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import trimesh
import viser

from planner_core.frames import FRAMES
from planner_core.iris import Region
from planner_core.kinematic import KinematicPlan

from .colors import FRAME_COLORS

FILL_OPACITY = 0.05
CURRENT_OPACITY = 0.22
EDGE_PX = 1.5
FEATURE_ANGLE_RAD = 1e-3   # adjacent triangles folded more than this share a drawn edge


def polytope_edges(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 2, 3) segments: the edges between the polytope's facets (not the triangulation's)."""
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    edges = mesh.face_adjacency_edges[mesh.face_adjacency_angles > FEATURE_ANGLE_RAD]
    return mesh.vertices[edges].astype(np.float32)


@dataclass
class DrawnRegion:
    region: Region
    fill: object
    edges: object
    region_id: int = -1     # its id in the plan its click reports


@dataclass
class RegionView:
    server: viser.ViserServer
    visible: dict[str, bool] = field(default_factory=lambda: {f: False for f in FRAMES})
    #: (frame, id(region)) -> DrawnRegion
    drawn: dict = field(default_factory=dict)
    #: frame -> [(plan region id, key)] of the latest plan
    by_frame: dict[str, list] = field(default_factory=dict)
    current: dict[str, tuple] = field(default_factory=dict)   # frame -> key of the region under the cursor
    on_click: Callable[[str], None] | None = None             # gets the text describing the clicked region

    def draw(self, plan: KinematicPlan) -> None:
        """The regions of `plan` (call inside the scene's atomic block)."""
        wanted = {(frame, id(plan.regions[i])): plan.regions[i] for frame in FRAMES for i in plan.frame_regions.get(frame, ())}
        for key in [k for k in self.drawn if k not in wanted or self.drawn[k].region is not wanted[k]]:
            drawn = self.drawn.pop(key)
            drawn.fill.remove()
            drawn.edges.remove()
        for key in self.current.values():
            if key in self.drawn:
                self.drawn[key].fill.opacity = FILL_OPACITY
        self.by_frame, self.current = {}, {}
        for frame in FRAMES:
            self.by_frame[frame] = []
            for region_id in plan.frame_regions.get(frame, ()):
                key = (frame, id(plan.regions[region_id]))
                if key not in self.drawn:
                    self.drawn[key] = self._add(frame, plan.regions[region_id])
                if self.drawn[key].region_id != region_id:
                    self._set_click(key, frame, region_id)
                self.by_frame[frame].append((region_id, key))

    def _add(self, frame: str, region: Region) -> DrawnRegion:
        vertices, faces = region.polytope.faces()
        color, name = FRAME_COLORS[frame], f"/regions/{frame}/{id(region)}"
        fill = self.server.scene.add_mesh_simple(f"{name}/fill", vertices, faces, color=color, opacity=FILL_OPACITY,
                                                 flat_shading=True, visible=self.visible[frame])
        edges = self.server.scene.add_line_segments(f"{name}/edges", polytope_edges(vertices, faces), colors=color,
                                                    thickness=EDGE_PX, thickness_units="screen", visible=self.visible[frame])
        return DrawnRegion(region, fill, edges)

    def _set_click(self, key: tuple, frame: str, region_id: int) -> None:
        drawn = self.drawn[key]
        drawn.region_id = region_id
        drawn.fill.remove_click_callback("all")
        drawn.fill.on_click(lambda _event: self.on_click and self.on_click(describe(frame, region_id, drawn.region)))

    def handles(self, frame: str) -> list:
        return [self.drawn[key].fill for _, key in self.by_frame.get(frame, ())]

    def set_visible(self, frame: str, visible: bool) -> None:
        self.visible[frame] = visible
        for _, key in self.by_frame.get(frame, ()):
            self.drawn[key].fill.visible = self.drawn[key].edges.visible = visible

    def highlight(self, plan: KinematicPlan, t: float) -> None:
        """Fill stronger the region each shown frame's piece at time t lies in."""
        for frame in FRAMES:
            if not self.visible[frame]:
                continue
            piece = next((p for p in plan.trajectories[frame].pieces if p.t0 <= t <= p.t1), None)
            key = next((k for i, k in self.by_frame.get(frame, ()) if piece is not None and i == piece.region), None)
            if key == self.current.get(frame):
                continue
            previous = self.current.get(frame)
            if previous in self.drawn:
                self.drawn[previous].fill.opacity = FILL_OPACITY
            if key is not None:
                self.drawn[key].fill.opacity = CURRENT_OPACITY
            self.current[frame] = key


def describe(frame: str, region_id: int, region: Region) -> str:
    seed = ", ".join(f"{v:.2f}" for v in np.asarray(region.seed, dtype=float))
    return f"{frame} region {region_id}: seed ({seed}) m, volume {1e3 * region.volume:.0f} L"
