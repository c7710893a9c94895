"""The fastest and most accelerated planned frame, and the largest junction jumps, of every packaged
sequence's kinematic plan, against verify.py's limits (MAX_SPEED, MAX_ACCELERATION, JUNCTION_TOL).

    MCPLAN_ROBOT_PATH=DIR python -m bench.motion_limits
"""

from __future__ import annotations

from pathlib import Path

from planner_core.errors import PlannerError
from planner_core.kinematic import plan_kinematic
from planner_core.reach import reach_polytopes
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence, parse_sequence
from planner_core.verify import JUNCTION_TOL, MAX_ACCELERATION, MAX_SPEED, verify_kinematic

COLUMNS = ("speed within limit", "acceleration within limit", "continuous position", "continuous velocity",
           "continuous acceleration")


def main() -> None:
    print(f"limits: speed {MAX_SPEED} m/s, acceleration {MAX_ACCELERATION} m/s², junctions {JUNCTION_TOL}")
    print(f"{'sequence':<34}{'m/s':>8}{'m/s²':>8}{'jump m':>10}{'m/s':>10}{'m/s²':>10}")
    folder = Path(__file__).resolve().parents[1] / "environments" / "sequences"
    for path in sorted(folder.glob("*.seq.toml")):
        parsed = parse_sequence(path)
        try:
            scene, robot = load_scene(parsed.environment), load_robot(parsed.robot)
            plan = plan_kinematic(scene, robot, load_sequence(path, scene, robot))
        except PlannerError as error:
            print(f"{path.name:<34}{error}")
            continue
        report = verify_kinematic(plan, scene, robot, reach_polytopes(robot))
        worst = [max(c.value for c in report.checks if c.name == name) for name in COLUMNS]
        print(f"{path.name:<34}{worst[0]:>8.3f}{worst[1]:>8.3f}{worst[2]:>10.1e}{worst[3]:>10.1e}{worst[4]:>10.1e}")


if __name__ == "__main__":
    main()
