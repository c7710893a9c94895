"""OCP (7): the multi-frame polygonal path.

Variables: one point per frame per layout index (Fig. 3). Minimise the summed path length of all
frames plus the knee–foot log barrier (8), subject to
  region      both ends of every edge of frame f inside that edge's region (frame-inflated scene),
  reach       H_f (x_f,i − x_T,i) <= d_f at every index i (f ≠ T),
  rigid link  ||x_F,i − x_K,i|| <= l for each leg,
  known       start and target points, fixed frames repeating their position.

Sign convention of the barrier (8), −Σ_k w_k log(σ_k (x_K − x_F)_k): only the vertical axis is
used (σ_z = +1, w = (0, 0, w_z)). The knee is above its ankle in every standing or stepping pose,
so (x_K − x_F)_z > 0 holds for any motion we plan; along x and y the difference changes sign when
the foot reaches ahead over the sill or steps sideways, so a signed barrier there would forbid
exactly the motions we need. Pushing the knee up against ||x_F − x_K|| <= l keeps the relaxed
link close to its true length, as the paper intends.

It is solved once per layout: warm re-plans keep its time distribution (see the package docstring).
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..frames import FOOT_OF, FRAMES
from ..geometry import Polytope
from ..iris import Region
from .families import Families
from .layout import Layout


@dataclass(frozen=True)
class PolygonalOptions:
    #: Weight of the knee-above-ankle log barrier (m of path per unit of log).
    barrier_weight: float = 0.02


@dataclass(frozen=True)
class PolygonalProblem:
    problem: cp.Problem
    points: dict[str, cp.Variable]
    families: Families
    equalities: list[cp.Constraint]

    def solution(self) -> dict[str, np.ndarray]:
        return {frame: np.asarray(var.value) for frame, var in self.points.items()}


def build_polygonal(
    layout: Layout, regions: list[Region], reach: dict[str, Polytope], link_length: dict[str, float],
    options: PolygonalOptions,
) -> PolygonalProblem:
    count = layout.points
    starts = layout.segment_start
    segment_of_point = np.zeros(count, dtype=int)
    for j in range(len(layout.points_per_segment)):
        segment_of_point[starts[j] + 1:starts[j + 1] + 1] = j
    points = {f: cp.Variable((count, 3), name=f"x_{f}") for f in FRAMES}
    families = Families()
    equalities: list[cp.Constraint] = []

    for frame in FRAMES:
        frame_layout = layout.frames[frame]
        x = points[frame]
        by_region: dict[int, set[int]] = {}
        for edge, region in enumerate(frame_layout.edge_regions, start=1):
            by_region.setdefault(region, set()).update((edge - 1, edge))
        for region, members in by_region.items():
            rows = sorted(members)
            families.add("region", frame, "linear", x[rows] @ regions[region].A.T, regions[region].b[None, :],
                         segment_of_point[rows])
        if frame != "T":
            polytope = reach[frame]
            families.add("reach", frame, "linear", (x - points["T"]) @ polytope.A.T, polytope.b[None, :], segment_of_point)
        index = sorted(frame_layout.known)
        equalities.append(x[index] == np.array([frame_layout.known[i] for i in index]))
        for group in frame_layout.equal:
            if len(group) > 1:
                equalities.append(x[list(group[1:])] == np.ones((len(group) - 1, 1)) @ x[group[0]][None, :])

    barrier = 0
    for knee, foot in FOOT_OF.items():
        families.add("rigid link", foot, "norm", points[foot] - points[knee], link_length[foot], segment_of_point)
        barrier = barrier - cp.sum(cp.log(points[knee][:, 2] - points[foot][:, 2]))
    length = sum(cp.sum(cp.norm(points[f][1:] - points[f][:-1], 2, axis=1)) for f in FRAMES)
    objective = cp.Minimize(length + options.barrier_weight * barrier)
    problem = cp.Problem(objective, families.strict() + equalities)
    return PolygonalProblem(problem, points, families, equalities)
