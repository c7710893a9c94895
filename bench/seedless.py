"""Every packaged sequence without any [[seeds]]: `mcplan plan` and `mcplan check` on copies of the
sequence and its environment with their [[seeds]] tables removed, and the result compared with the
plan of the packaged (seeded) files.

    python bench/seedless.py [--robot-path P]

    python bench/seedless.py --against DIR    # also against plans of the seeded files in DIR

Per sequence: the exit codes of `mcplan plan` and `mcplan check` on the seedless copies, the
automatic seeds the planner placed, and the largest difference (m) between the Bézier control
points of the seedless plan and of the seeded one (None when their pieces differ in number): the
seeded plan of this tree, and with --against the plan JSON `DIR/<sequence>.plan.json` (e.g. written
by `mcplan plan` of an earlier commit, for an A/B).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import tomlkit

from planner_core.kinematic import KinematicPlanner
from planner_core.robot import load_robot
from planner_core.scene import load_scene, resolve_environment
from planner_core.sequence import load_sequence, parse_sequence
from workbench.cli import main as mcplan

SEQUENCES = Path(__file__).resolve().parents[1] / "environments" / "sequences"


def seedless_copy(sequence: Path, folder: Path) -> Path:
    """Copies of the sequence and its environment without [[seeds]]; returns the sequence's."""
    document = tomlkit.parse(sequence.read_text())
    environment = resolve_environment(str(document["environment"]), sequence.parent)
    scene = tomlkit.parse(environment.read_text())
    for table in (document, scene):
        table.pop("seeds", None)
    scene_copy = folder / environment.name
    scene_copy.write_text(tomlkit.dumps(scene))
    document["environment"] = str(scene_copy)
    copy = folder / sequence.name
    copy.write_text(tomlkit.dumps(document))
    return copy


def quiet(argv: list[str]) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return mcplan(argv)


def plan_of(path: Path, robot_path: str | None):
    parsed = parse_sequence(path)
    scene = load_scene(parsed.environment)
    robot = load_robot(parsed.robot, search_path=robot_path)
    return KinematicPlanner(scene, robot).plan(load_sequence(path, scene, robot))


def compare(sequence: Path, folder: Path, robot_path: str | None, against: Path | None) -> dict:
    copy = seedless_copy(sequence, folder)
    out = folder / f"{sequence.stem}.plan.json"
    extra = ["--robot-path", robot_path] if robot_path else []
    planned = quiet(["plan", str(copy), "--out", str(out), *extra])
    checked = quiet(["check", str(out), *extra]) if out.exists() else None
    seeded, seedless = plan_of(sequence, robot_path), plan_of(copy, robot_path)
    result = {
        "plan_exit": planned, "check_exit": checked,
        "auto_seeds": sum(s.origin == "auto" for s in seedless.seeds),
        "vs_seeded_max_difference_m": difference(control_points(seeded), control_points(seedless)),
        "seedless_total_s": round(seedless.timings_s["total"], 3),
    }
    if against is not None:
        frames = json.loads((against / f"{sequence.stem}.plan.json").read_text())["kinematic"]["frames"]
        earlier = {f: [np.asarray(p["control_points"]) for p in pieces] for f, pieces in frames.items()}
        result["vs_against_max_difference_m"] = difference(earlier, control_points(seedless))
    return result


def control_points(plan) -> dict[str, list[np.ndarray]]:
    return {f: [p.control_points for p in tr.pieces] for f, tr in plan.trajectories.items()}


def difference(a: dict, b: dict) -> float | None:
    """Largest |Δ| (m) between two plans' control points; None when their pieces differ in number."""
    if any(len(a[f]) != len(b[f]) for f in a):
        return None
    return max(float(np.abs(p - q).max()) for f in a for p, q in zip(a[f], b[f]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot-path", default=os.environ.get("MCPLAN_ROBOT_PATH"))
    parser.add_argument("--against", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        results = {p.stem: compare(p, Path(folder), args.robot_path, args.against) for p in sorted(SEQUENCES.glob("*.seq.toml"))}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
