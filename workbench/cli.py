"""The `mcplan` command. Only `mcplan serve` imports viser (lazily, inside its handler)."""

from __future__ import annotations

import argparse
import sys

from planner_core.errors import PlannerError

from .simulate_command import add_simulate_command
from .sweep_commands import add_sweep_commands

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
FIRST_PLAN_TIMEOUT_S = 60.0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mcplan", description="Humanoid multi-contact planning workbench.")
    commands = parser.add_subparsers(dest="command", required=True)

    serve = commands.add_parser("serve", help="open the browser workbench (viser)")
    serve.add_argument("sequence", nargs="?", default=None,
                       help="packaged sequence name or *.seq.toml path (default: g1_knee_knocker)")
    serve.add_argument("--robot", default=None, help="robot profile name or TOML path")
    serve.add_argument("--env", default=None, help="environment name or TOML path")
    serve.add_argument("--robot-path", default=None, help="model search path (colon-separated), as $MCPLAN_ROBOT_PATH")
    serve.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default: {DEFAULT_HOST}, this machine only)")
    serve.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default: {DEFAULT_PORT})")
    serve.add_argument("--workdir", default=None, help="folder the Files tab opens and saves in (default: the current directory)")
    serve.add_argument("--no-token", action="store_true",
                       help="serve without the URL token (other origins are still refused); for trusted single-user machines")
    serve.set_defaults(handler=run_serve)

    plan = commands.add_parser("plan", help="plan a motion sequence headless and print a stage table")
    plan.add_argument("sequence", help="*.seq.toml file")
    plan.add_argument("--out", default=None, help="write the plan JSON here")
    plan.add_argument("--dynamic", action="store_true", help="also run the full-body dynamic stage (slow)")
    plan.add_argument("--robot-path", default=None, help="model search path (colon-separated), as $MCPLAN_ROBOT_PATH")
    plan.set_defaults(handler=run_plan)

    check = commands.add_parser("check", help="verify a plan JSON independently; exit 1 when a check fails, "
                                              "2 when the file is unusable")
    check.add_argument("plan", help="plan JSON written by `mcplan plan` or the workbench")
    check.add_argument("--robot-path", default=None, help="model search path (colon-separated), as $MCPLAN_ROBOT_PATH")
    check.set_defaults(handler=run_check)

    reach = commands.add_parser("reach", help="(re)build a robot's reach polytopes and print their sizes")
    reach.add_argument("robot", help="robot profile name (g1, talos, valkyrie, ergocub) or TOML path")
    reach.add_argument("--robot-path", default=None, help="model search path (colon-separated), as $MCPLAN_ROBOT_PATH")
    reach.set_defaults(handler=run_reach)
    add_sweep_commands(commands)
    add_simulate_command(commands)
    return parser


def run_serve(args: argparse.Namespace) -> int:
    serve(sequence=args.sequence, robot=args.robot, env=args.env, host=args.host, port=args.port, robot_path=args.robot_path,
          workdir=args.workdir, token=not args.no_token)
    return 0


def serve(sequence: str | None = None, robot: str | None = None, env: str | None = None,
          host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, robot_path: str | None = None,
          workdir: str | None = None, token: bool = True) -> None:
    """Run the workbench until Ctrl-C or SIGTERM. `sequence` is a packaged name or a path; with only
    robot/env a standing one-segment sequence is started (Session.open). Binds `host`; only pages of
    its own origin holding the printed URL's token connect (workbench.security; no token needed with
    `token=False`). Files open and save in `workdir` (default: the current directory)."""
    from .app import build_app
    from .files import Workspace
    from .lifetime import serve_until_stopped
    from .security import new_token, start_server
    from .session import Session

    workspace = Workspace.at(workdir)
    session = Session.open(sequence, robot=robot, env=env, robot_path=robot_path)
    running = start_server(host, port, new_token() if token else None)
    workbench = build_app(running.server, session, workspace=workspace)

    def ready() -> None:
        # the first plan is computed and drawn before the URL is printed: a page that connects gets it at once
        try:
            session.wait_for(0, FIRST_PLAN_TIMEOUT_S)
        except TimeoutError:
            print(f"mcplan workbench: the first plan is still running after {FIRST_PLAN_TIMEOUT_S:.0f} s", flush=True)
        print(f"mcplan workbench on {running.url} — {session.robot.name} in {session.scene.name!r}, "
              f"files in {workspace.workdir}; Ctrl-C to stop", flush=True)

    serve_until_stopped(workbench, running.server, ready=ready)


def run_plan(args: argparse.Namespace) -> int:
    from planner_core.inputs import read_inputs
    from planner_core.kinematic import plan_verified
    from planner_core.plan_io import write_plan

    inputs = read_inputs(args.sequence, args.robot_path)
    scene, robot, sequence = inputs.scene, inputs.robot, inputs.sequence
    verified = plan_verified(scene, robot, sequence)
    plan = verified.plan
    print(stage_table(plan))
    reports = [("kinematic", verified.report)]
    dynamic = None
    if args.dynamic:
        from planner_core.dynamic import plan_dynamic
        from planner_core.verify_dynamic import contact_targets, verify_dynamic

        dynamic = plan_dynamic(plan, robot, scene, progress=print_progress)
        print(f"dynamic: status {dynamic.status}, {dynamic.report.iterations} iterations")
        reports.append(("dynamic", verify_dynamic(dynamic, robot, scene, targets=contact_targets(plan))))
    for stage, report in reports:
        print(f"verify {stage}: {len(report.checks) - len(report.failed)}/{len(report.checks)} checks passed")
        for check in report.failed:
            print(f"  FAIL {check.name} {check.frame}: {check.value:.3g} (tolerance {check.tolerance:.3g}) {check.detail}")
    if args.out:
        write_plan(args.out, plan, dynamic)
        print(f"wrote {args.out}")
    return 0 if all(report.passed for _, report in reports) else 1


def print_progress(iteration: int, cost: float, gap: float) -> None:
    print(f"  iteration {iteration:4d}  cost {cost:.4g}  feasibility gap {gap:.3g}", flush=True)


def stage_table(plan) -> str:
    """Regions, pieces and timings of a kinematic plan, one line per frame and per stage."""
    lines = [f"robot {plan.robot}, environment {plan.environment}, {len(plan.sequence.segments)} segments, "
             f"{plan.duration:.1f} s, status {plan.status}"]
    lines.append(f"{'frame':<6}{'regions':>8}{'pieces':>8}{'region volumes m^3':>40}")
    for frame, trajectory in plan.trajectories.items():
        ids = plan.frame_regions[frame]
        volumes = ", ".join(f"{plan.regions[i].volume:.2f}" for i in ids)
        lines.append(f"{frame:<6}{len(ids):>8}{len(trajectory.pieces):>8}{volumes:>40}")
    lines.append(f"{'stage':<22}{'seconds':>9}  solver")
    for stage in ("iris", "polygonal", "bezier", "total"):
        solver = plan.solvers.get(stage, "")
        lines.append(f"{stage:<22}{plan.timings_s[stage]:>9.3f}  {solver}")
    return "\n".join(lines)


def run_check(args: argparse.Namespace) -> int:
    """Exit 0 when every check passes, 1 when one fails, 2 (from main) when the file is unusable."""
    from planner_core.check_plan import check_plan_file

    result = check_plan_file(args.plan, args.robot_path)
    for stage, report in result.reports:
        print(f"{stage} plan:\n{report.table()}")
    print("PASS" if not result.failed else f"FAIL: {result.failed} checks failed")
    return 0 if not result.failed else 1


def run_reach(args: argparse.Namespace) -> int:
    from planner_core.reach import reach_polytopes
    from planner_core.robot import load_robot

    robot = load_robot(args.robot, search_path=args.robot_path)
    polytopes = reach_polytopes(robot, rebuild=True)
    print(f"{'frame':<6}{'planes':>8}{'volume m^3':>14}")
    for frame, polytope in polytopes.items():
        print(f"{frame:<6}{len(polytope.b):>8}{polytope.volume:>14.4f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except PlannerError as error:
        print(f"mcplan {args.command}: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
