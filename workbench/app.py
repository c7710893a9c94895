"""The workbench server: one shared session state, drawn into a viser scene.

This first version shows the scene's obstacles, contact surfaces and the IRIS regions grown from
the scene's seeds, with a toggle per region and a status line.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import viser

from planner_core.iris import Region, grow_region
from planner_core.scene import Scene, load_scene

from .colors import OBSTACLE_COLOR, REGION_COLOR, SURFACE_COLOR

SURFACE_HALF_SIZE = 0.3  # m, drawn extent of a contact surface patch


@dataclass
class Workbench:
    """Server-side state shared by every connected tab."""

    server: viser.ViserServer
    scene: Scene
    regions: list[Region] = field(default_factory=list)
    region_handles: list = field(default_factory=list)
    status: viser.GuiInputHandle | None = None


def draw_scene(server: viser.ViserServer, scene: Scene) -> None:
    """Obstacles as grey hulls, contact surfaces as thin translucent squares."""
    for obstacle in scene.obstacles:
        vertices, faces = obstacle.polytope.faces()
        server.scene.add_mesh_simple(
            f"/obstacles/{obstacle.name}", vertices, faces, color=OBSTACLE_COLOR, flat_shading=True
        )
    for surface in scene.surfaces:
        vertices, faces = surface_patch(surface.point, surface.normal, SURFACE_HALF_SIZE)
        server.scene.add_mesh_simple(
            f"/surfaces/{surface.name}", vertices, faces, color=SURFACE_COLOR, opacity=0.35, side="double"
        )


def surface_patch(point: np.ndarray, normal: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """A square of side 2·half in the plane (point, normal), lifted 1 mm along the normal."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    centre = point + 1e-3 * normal
    vertices = np.array([centre + half * (su * u + sv * v) for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return vertices, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)


def draw_regions(workbench: Workbench) -> None:
    workbench.region_handles = []
    for i, region in enumerate(workbench.regions):
        vertices, faces = region.polytope.faces()
        handle = workbench.server.scene.add_mesh_simple(
            f"/regions/{i}", vertices, faces, color=REGION_COLOR, opacity=0.2, flat_shading=True
        )
        workbench.region_handles.append(handle)
        workbench.server.scene.add_icosphere(f"/seeds/{i}", radius=0.02, color=REGION_COLOR, position=region.seed)


def build_app(server: viser.ViserServer, scene: Scene) -> Workbench:
    """Populate `server` with the scene, its regions and the GUI; returns the shared state."""
    workbench = Workbench(server=server, scene=scene)
    draw_scene(server, scene)
    started = time.perf_counter()
    workbench.regions = [grow_region(scene, seed) for seed in scene.seeds]
    elapsed_ms = 1e3 * (time.perf_counter() - started)
    draw_regions(workbench)
    workbench.status = server.gui.add_text(
        "Status", initial_value=f"{len(workbench.regions)} IRIS regions in {elapsed_ms:.1f} ms", disabled=True
    )
    with server.gui.add_folder("Regions"):
        for i in range(len(workbench.regions)):
            toggle = server.gui.add_checkbox(f"region {i}", initial_value=True)
            toggle.on_update(lambda event, i=i: set_region_visible(workbench, i, event.target.value))
    return workbench


def set_region_visible(workbench: Workbench, index: int, visible: bool) -> None:
    workbench.region_handles[index].visible = visible


def serve(env: str, host: str, port: int) -> None:
    """Run the workbench until interrupted (Ctrl-C)."""
    scene = load_scene(env)
    server = viser.ViserServer(host=host, port=port)
    build_app(server, scene)
    print(f"mcplan workbench on http://{host}:{port} — scene {scene.name!r}; Ctrl-C to stop")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        server.stop()
