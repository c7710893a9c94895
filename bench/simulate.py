"""Simulation benchmark: each packaged sequence's dynamic plan rolled out in MuJoCo (planner_core.simulate).

    python bench/simulate.py [--sequences g1_knee_knocker valkyrie_knee_knocker ...] [--plans DIR]
                             [--replan] [--repeat 3] [--json out.json] [--robot-path P]
                             [--option NAME=VALUE ...] [--profile N]

For each sequence: the dynamic plan (`mcplan plan SEQ --dynamic`, cached as DIR/<sequence>.plan.json,
default /tmp/mcplan-plans; --replan or deleting a file plans anew: a cached plan is not checked
against the tree that made it), then `simulate` `--repeat` times (MuJoCo is deterministic,
proxsuite's solutions only to ~1e-11, so reruns can part ways where the motion is unstable: the
repeats time the rollout and show whether its verdict holds across them), the summary of the first,
and an independent replay of its ctrl in the written model.xml. Bars (issue "mcplan simulate"):
crossed in every repeat (base and both feet past the obstacles, upright, no external help, friction
= the plan's μ), slip <= 2 cm, penetration <= 1 cm, the replay equal to the record, and a 15 s
crossing's wall time <= 60 s (the median of the repeats' ratios to real time, times 15 s). It ends
with a Markdown table of every repeat's figures and the load average beside each.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from planner_core.dynamic.result import DynamicPlan  # noqa: E402
from planner_core.plan_io import read_plan_document  # noqa: E402
from planner_core.robot import load_robot  # noqa: E402
from planner_core.scene import load_scene  # noqa: E402
from planner_core.simulate import SimulateOptions, read_rollout, replay, simulate, summarise, write_rollout  # noqa: E402

SEQUENCES = ("g1_knee_knocker", "valkyrie_knee_knocker", "ergocub_knee_knocker", "g1_high_step_rail", "g1_duck_beam",
             "talos_knee_knocker")
SLIP_BAR, PENETRATION_BAR, WALL_BAR = 0.02, 0.01, 60.0


def dynamic_plan(sequence: str, plans: Path, robot_path: str | None) -> Path:
    path = plans / f"{sequence}.plan.json"
    if not path.is_file():
        plans.mkdir(parents=True, exist_ok=True)
        command = [sys.executable, "-m", "workbench.cli", "plan", f"environments/sequences/{sequence}.seq.toml",
                   "--dynamic", "--out", str(path)] + (["--robot-path", robot_path] if robot_path else [])
        subprocess.run(command, cwd=ROOT, check=False, stdout=subprocess.DEVNULL)
    return path


def run(sequence: str, plans: Path, repeat: int, robot_path: str | None, options: SimulateOptions | None = None) -> dict:
    path = dynamic_plan(sequence, plans, robot_path)
    if not path.is_file():
        return {"sequence": sequence, "error": "the dynamic stage wrote no plan"}
    document = read_plan_document(path)
    plan = DynamicPlan.from_json_dict(document["dynamic"])
    robot, scene = load_robot(plan.robot, search_path=robot_path), load_scene(plan.environment)
    ratios, walls, loads, repeats, first = [], [], [], [], None
    for _ in range(repeat):
        rollout = simulate(plan, robot, scene, options)
        loads.append(os.getloadavg()[0])
        again = summarise(rollout, plan, robot, scene)
        walls.append(rollout.wall_seconds)
        ratios.append(again.realtime_ratio)
        repeats.append({"crossed": again.crossed, "fell": again.fell, "max_slip_m": again.max_slip_m,
                        "max_penetration_m": again.max_penetration_m})
        first = first or (rollout, again)
    rollout, summary = first
    with tempfile.TemporaryDirectory() as out:
        write_rollout(out, rollout, summary)
        check = replay(*read_rollout(out))
    wall, ratio = statistics.median(walls), statistics.median(ratios)
    return {
        "sequence": sequence, "plan_status": plan.status, **summary.to_json_dict(),
        "wall_median_s": wall, "walls_s": walls, "realtime_ratio_median": ratio,
        "load_average_1min": loads, "repeats": repeats, "rows": summary.rows(),
        "replay_max_qpos_error": check.max_qpos_error, "replay_max_qvel_error": check.max_qvel_error,
        "bars": {"crossed": all(x["crossed"] for x in repeats), "slip": summary.max_slip_m <= SLIP_BAR,
                 "penetration": summary.max_penetration_m <= PENETRATION_BAR,
                 "replay": check.max_qpos_error == 0.0 and check.max_qvel_error == 0.0,
                 "wall_15s": ratio * 15.0 <= WALL_BAR},
    }


def table(results: list[dict]) -> str:
    """The per-sequence figures as a Markdown table, over the repeats (the rollouts are deterministic
    only to proxsuite's last bits, see docs/simulate.md, so each repeat's verdict is listed); the load
    average is the 1-minute one after each repeat: wall times compare only at a similar load."""
    rows = ["| sequence | crossed | fell at | max slip | max penetration | wall (median wall / simulated) | 15 s rollout | load |",
            "|---|---|---|---|---|---|---|---|"]
    for r in results:
        if "error" in r:
            rows.append(f"| {r['sequence']} | {r['error']} | | | | | | |")
            continue
        runs = r["repeats"]
        crossed = sum(x["crossed"] for x in runs)
        fell = ", ".join("-" if x["fell"] is None else f"{x['fell']:.2f} s" for x in runs)
        slip = [f"{100 * x['max_slip_m']:.1f}" for x in runs]
        depth = [f"{1000 * x['max_penetration_m']:.1f}" for x in runs]
        rows.append(f"| {r['sequence']} | {'yes' if crossed == len(runs) else 'no'} ({crossed}/{len(runs)}) | {fell} | "
                    f"{'/'.join(slip)} cm | {'/'.join(depth)} mm | "
                    f"{', '.join(f'{w:.1f}' for w in r['walls_s'])} s ({r['realtime_ratio_median']:.2f}x) | "
                    f"{15.0 * r['realtime_ratio_median']:.0f} s | {', '.join(f'{x:.1f}' for x in r['load_average_1min'])} |")
    return "\n".join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequences", nargs="+", default=list(SEQUENCES))
    parser.add_argument("--plans", default="/tmp/mcplan-plans", help="folder caching the dynamic plans")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--replan", action="store_true", help="plan the sequences anew instead of using the cached plans")
    parser.add_argument("--robot-path", default=None)
    parser.add_argument("--json", default=None)
    parser.add_argument("--profile", type=int, default=0, metavar="N",
                        help="run the first repeat under cProfile and print its N most expensive functions (own time)")
    parser.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                        help="a SimulateOptions field other than gains, e.g. cop_fraction=0.9 (an A/B of the controller)")
    args = parser.parse_args()
    try:
        options = SimulateOptions(**{name: float(value) for name, value in (o.split("=", 1) for o in args.option)})
    except (TypeError, ValueError) as error:
        parser.error(f"--option: {error}")
    results = []
    for sequence in args.sequences if args.replan else ():
        (Path(args.plans) / f"{sequence}.plan.json").unlink(missing_ok=True)
    for sequence in args.sequences:
        profile = cProfile.Profile() if args.profile else None
        if profile is not None:
            profile.enable()
        result = run(sequence, Path(args.plans), args.repeat, args.robot_path, options)
        if profile is not None:
            profile.disable()
            pstats.Stats(profile).sort_stats("tottime").print_stats(args.profile)
        results.append(result)
        if "error" in result:
            print(f"{sequence}: {result['error']}")
            continue
        print(f"{sequence}: crossed {result['crossed']} ({result['status']}, fell {result['fell']}), "
              f"slip {100 * result['max_slip_m']:.2f} cm, penetration {1000 * result['max_penetration_m']:.1f} mm, "
              f"wall {result['wall_median_s']:.1f} s for {result['simulated_seconds']:.2f} s "
              f"({result['realtime_ratio_median']:.2f}x real time; runs {', '.join(f'{w:.1f}' for w in result['walls_s'])}), "
              f"replay error {result['replay_max_qpos_error']:.1e}; bars {result['bars']}")
        for name, value in result["rows"]:
            print(f"    {name}: {value}")
        for event in result["events"]:
            print(f"    {event}")
    print(table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
