"""`mcplan simulate PLAN.json --out DIR`: the plan's dynamic result replayed in MuJoCo
(planner_core.simulate); exits 1 when the robot does not cross."""

from __future__ import annotations

import argparse


def add_simulate_command(commands) -> None:
    simulate = commands.add_parser("simulate", help="replay a dynamic plan in MuJoCo under the whole-body controller")
    simulate.add_argument("plan", help="plan JSON with a dynamic result (`mcplan plan SEQ --dynamic --out PLAN.json`)")
    simulate.add_argument("--out", required=True, help="folder for model.xml, assets/, rollout.npz and summary.json")
    simulate.add_argument("--robot-path", default=None, help="model search path (colon-separated), as $MCPLAN_ROBOT_PATH")
    simulate.set_defaults(handler=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    from planner_core.dynamic.result import DynamicPlan
    from planner_core.errors import SpecError
    from planner_core.plan_io import read_plan_document
    from planner_core.robot import load_robot
    from planner_core.scene import load_scene
    from planner_core.sequence import sequence_from_table
    from planner_core.simulate import simulate, summarise, write_rollout

    document = read_plan_document(args.plan)
    if "dynamic" not in document:
        raise SpecError(args.plan, "dynamic", "the plan has no dynamic result: plan it with `mcplan plan SEQ --dynamic`")
    sequence = sequence_from_table(document["sequence"], args.plan)
    scene = load_scene(sequence.environment)
    robot = load_robot(sequence.robot, search_path=args.robot_path)
    plan = DynamicPlan.from_json_dict(document["dynamic"])
    rollout = simulate(plan, robot, scene, progress=lambda t, total: print(f"  t = {t:5.2f} / {total:.2f} s", end="\r", flush=True))
    summary = summarise(rollout, plan, robot, scene)
    out = write_rollout(args.out, rollout, summary)
    print()
    for name, value in summary.rows():
        print(f"{name:<30}{value}")
    for event in summary.events:
        print(f"  {event}")
    print(f"wrote {out / 'model.xml'}, {out / 'rollout.npz'}, {out / 'summary.json'}")
    return 0 if summary.crossed else 1
