"""Which free-space search should place the automatic IRIS seeds: the voxel-grid Dijkstra of
planner_core.free_space, or OMPL's RRTConnect (PyPI `ompl`, not a dependency of mcplan)?

    pip install --target DIR ompl==2.0.1 && PYTHONPATH=DIR python -m bench.cover_search [--runs 5] [--door NAME ...]

On every door of bench/doors.py (G1, no seeds), the whole G1 crossing is planned with each search
plugged into the cover (`regions.free_path`): success, automatic seeds placed, the cover's time
(the plan's IRIS stage, medians over `runs` fresh planners; OMPL's runs use RNG seeds 1..runs), and
the search's own time. Then the knee-knocker with its sill raised to 8 cm under the header (no
passage for the foot's 10 cm): the grid proves it disconnected and names the narrowest point; RRTConnect
can only run out of time (1 s here).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from planner_core.errors import InfeasibleError
from planner_core.free_space import STEP, free_path
from planner_core.kinematic import KinematicPlanner
from planner_core.kinematic import regions as regions_module
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence, parse_sequence
from planner_core.verify import verify_kinematic
from planner_core.reach import reach_polytopes

sys.path.insert(0, str(Path(__file__).resolve().parent))
from doors import Door, family, write_door  # noqa: E402

#: OMPL's time budget per query (s).
OMPL_TIME = 1.0


def ompl_path(scene, clearance: float, start, goal, seed: int) -> np.ndarray | None:
    """RRTConnect in the domain box, states valid outside Scene.inflated(clearance), motions checked
    every STEP m; the simplified path resampled every STEP m (for the cover's walk)."""
    from ompl import base as ob, geometric as og, util as ou

    ou.RNG.setSeed(seed)
    ou.setLogLevel(ou.LOG_NONE)
    lower, upper = scene.domain_bounds
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for k in range(3):
        bounds.setLow(k, float(lower[k]))
        bounds.setHigh(k, float(upper[k]))
    space.setBounds(bounds)
    grown = scene.inflated(clearance)
    A = [o.A for o in grown.obstacles]
    b = [o.b for o in grown.obstacles]

    def valid(state) -> bool:
        p = np.array([state[0], state[1], state[2]])
        return not any(np.all(a @ p < c) for a, c in zip(A, b))

    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(valid)
    setup.getSpaceInformation().setStateValidityCheckingResolution(STEP / float(np.max(upper - lower)))
    first, last = space.allocState(), space.allocState()
    for k in range(3):
        first[k], last[k] = float(start[k]), float(goal[k])
    setup.setStartAndGoalStates(first, last)
    setup.setPlanner(og.RRTConnect(setup.getSpaceInformation()))
    if not setup.solve(OMPL_TIME) or not setup.haveExactSolutionPath():
        return None
    setup.simplifySolution()
    path = setup.getSolutionPath()
    corners = np.array([[path.getState(i)[k] for k in range(3)] for i in range(path.getStateCount())])
    points = [corners[0]]
    for a, c in zip(corners[:-1], corners[1:]):
        count = max(int(np.ceil(np.linalg.norm(c - a) / STEP)), 1)
        points.extend(a + (c - a) * t for t in np.arange(1, count + 1) / count)
    return np.array(points)


def plan_with(search, path: Path, robot, runs: int) -> dict:
    """Cold plans of one sequence with `search(scene, clearance, start, goal, run)` as the cover's."""
    iris, spent, seeds, verified, failures = [], [], [], True, 0
    for run in range(1, runs + 1):
        scene = load_scene(parse_sequence(path).environment)
        sequence = load_sequence(path, scene, robot)
        clock = [0.0]

        def timed(scene_, clearance, start, goal):
            started = time.perf_counter()
            try:
                return search(scene_, clearance, start, goal, run)
            finally:
                clock[0] += time.perf_counter() - started

        regions_module.free_path = timed
        try:
            plan = KinematicPlanner(scene, robot).plan(sequence)
        except InfeasibleError:
            failures += 1
            continue
        finally:
            regions_module.free_path = free_path
        iris.append(plan.timings_s["iris"])
        spent.append(clock[0])
        seeds.append(sum(s.origin == "auto" for s in plan.seeds))
        verified &= verify_kinematic(plan, scene, robot, reach_polytopes(robot)).passed
    return {"failures": failures, "verified": bool(verified),
            "auto_seeds_median": float(np.median(seeds)) if seeds else None,
            "iris_median_s": round(float(np.median(iris)), 3) if iris else None,
            "search_median_s": round(float(np.median(spent)), 4) if spent else None}


def disconnected(folder: Path) -> dict:
    """The knee-knocker's opening with the sill 8 cm under the header (bench/doors.py's Door)."""
    scene = load_scene(folder / f"{Door(sill=1.77, width=0.764, header=1.85).name}.toml")
    start, goal = np.array([0.018, 0.119, 0.053]), np.array([0.52, 0.12, 0.053])
    started = time.perf_counter()
    grid = free_path(scene, 0.05, start, goal)
    grid_s = time.perf_counter() - started
    started = time.perf_counter()
    found = ompl_path(scene, 0.05, start, goal, seed=1)
    return {"grid": {"path": grid is not None, "seconds": round(grid_s, 3)},
            "rrtconnect": {"path": found is not None, "seconds": round(time.perf_counter() - started, 3)}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--door", nargs="+", default=None, help="only these doors (e.g. door_s35_w65_h175)")
    args = parser.parse_args()
    robot = load_robot("g1")
    reach_polytopes(robot)
    searches = {"grid": lambda scene, r, a, b, run: free_path(scene, r, a, b), "rrtconnect": ompl_path}
    doors = {}
    with tempfile.TemporaryDirectory() as folder:
        for door in (d for d in family() if not args.door or d.name in args.door):
            path = write_door(door, Path(folder))
            doors[door.name] = {name: plan_with(search, path, robot, args.runs) for name, search in searches.items()}
        write_door(Door(sill=1.77, width=0.764, header=1.85), Path(folder))
        narrow = disconnected(Path(folder))
    summary = {
        name: {key: float(np.median([d[name][key] for d in doors.values() if d[name][key] is not None]))
               for key in ("auto_seeds_median", "iris_median_s", "search_median_s")}
        | {"failures": sum(d[name]["failures"] for d in doors.values()),
           "all_verified": all(d[name]["verified"] for d in doors.values())}
        for name in searches
    }
    print(json.dumps({"doors": doors, "summary": summary, "disconnected": narrow}, indent=2))


if __name__ == "__main__":
    main()
