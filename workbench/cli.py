"""The `mcplan` command. Only `mcplan serve` imports viser (lazily, inside its handler)."""

from __future__ import annotations

import argparse
import sys

from planner_core.errors import PlannerError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mcplan", description="Humanoid multi-contact planning workbench.")
    commands = parser.add_subparsers(dest="command", required=True)

    serve = commands.add_parser("serve", help="open the browser workbench (viser)")
    serve.add_argument("--env", default="knee_knocker", help="environment name or TOML path (default: knee_knocker)")
    serve.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default: {DEFAULT_HOST}, this machine only)")
    serve.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default: {DEFAULT_PORT})")
    serve.set_defaults(handler=run_serve)

    reach = commands.add_parser("reach", help="(re)build a robot's reach polytopes and print their sizes")
    reach.add_argument("robot", help="robot profile name (g1, talos, valkyrie, ergocub) or TOML path")
    reach.add_argument("--robot-path", default=None, help="model search path (colon-separated), as $MCPLAN_ROBOT_PATH")
    reach.set_defaults(handler=run_reach)
    return parser


def run_serve(args: argparse.Namespace) -> int:
    from .app import serve

    serve(env=args.env, host=args.host, port=args.port)
    return 0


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
