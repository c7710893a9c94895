"""IRIS benchmark: median milliseconds per region and region volumes, as JSON.

    python bench/iris.py [--repeats 7]

Two cases: the knee-knocker scene (seeds where the planner grows regions: before, in and past the
door, around the sill and hand holds), and 100 random boxes in a 10 m × 10 m × 3 m domain.
Targets (2-core machine): <= 5 ms median per region on the knee-knocker, <= 50 ms with 100 boxes.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from planner_core.geometry import Polytope
from planner_core.iris import grow_region
from planner_core.scene import Obstacle, Scene, Start, load_scene

KNEE_KNOCKER_SEEDS = [
    [-0.3, 0.0, 0.8], [0.355, 0.0, 1.0], [0.8, 0.0, 0.8], [0.0, 0.1, 0.05], [0.7, 0.1, 0.05],
    [0.355, 0.0, 0.5], [0.25, 0.3, 1.1], [0.45, -0.3, 1.1], [0.1, -0.1, 0.45], [0.6, 0.0, 1.5],
]


def random_box_scene(count: int, rng: np.random.Generator) -> Scene:
    lower, upper = np.array([-5.0, -5.0, 0.0]), np.array([5.0, 5.0, 3.0])
    obstacles = []
    for i in range(count):
        centre = rng.uniform(lower, upper)
        half = rng.uniform(0.1, 0.5, size=3)
        obstacles.append(Obstacle(f"box{i}", "box", Polytope.from_vertices(corners(centre - half, centre + half))))
    return Scene(
        name=f"random_boxes_{count}", description="", path=None, domain=Polytope.box(lower, upper),
        obstacles=tuple(obstacles), surfaces=(), start=Start(xy=np.zeros(2), yaw=0.0), seeds=(),
    )


def corners(lower, upper) -> np.ndarray:
    return np.array([[x, y, z] for x in (lower[0], upper[0]) for y in (lower[1], upper[1]) for z in (lower[2], upper[2])])


def free_seeds(scene: Scene, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    lower, upper = scene.domain_bounds
    seeds = []
    while len(seeds) < count:
        point = rng.uniform(lower + 0.05, upper - 0.05)
        if scene.obstacle_containing(point, tol=-0.02) is None:  # 2 cm clear of every box
            seeds.append(point)
    return seeds


def measure(scene: Scene, seeds, repeats: int) -> dict:
    per_seed_ms, volumes, iterations, constraints = [], [], [], []
    for seed in seeds:
        grow_region(scene, seed)  # warm caches (obstacle stacking), as in a live session
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            region = grow_region(scene, seed)
            times.append(time.perf_counter() - start)
        per_seed_ms.append(1e3 * float(np.median(times)))
        volumes.append(region.volume)
        iterations.append(region.iterations)
        constraints.append(len(region.b))
    return {
        "median_ms_per_region": round(float(np.median(per_seed_ms)), 3),
        "per_seed_median_ms": [round(t, 3) for t in per_seed_ms],
        "region_volumes_m3": [round(v, 4) for v in volumes],
        "iterations": iterations,
        "half_spaces": constraints,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    knee = load_scene("knee_knocker")
    boxes = random_box_scene(100, rng)
    result = {
        "knee_knocker": measure(knee, KNEE_KNOCKER_SEEDS, args.repeats),
        "random_boxes_100": measure(boxes, free_seeds(boxes, 10, rng), args.repeats),
        "targets_ms": {"knee_knocker": 5.0, "random_boxes_100": 50.0},
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
