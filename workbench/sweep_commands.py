"""`mcplan sweep` and `mcplan sweep-report` (planner_core.sweep)."""

from __future__ import annotations

import argparse
import signal
import sys


def add_sweep_commands(commands) -> None:
    sweep = commands.add_parser("sweep", help="plan every point of a *.sweep.toml on Ray; rows in DIR/results.parquet")
    sweep.add_argument("file", help="*.sweep.toml file (docs/formats.md)")
    sweep.add_argument("--out", required=True, help="results folder (re-running the same command resumes it)")
    sweep.add_argument("--address", default=None, help="join this Ray cluster (e.g. auto) instead of starting one here")
    sweep.add_argument("--workers", type=int, default=None, help="worker processes (default: one per CPU)")
    sweep.add_argument("--threads", type=int, default=None, help="threads per worker (default: CPUs / workers)")
    sweep.add_argument("--robot-path", default=None, help="model search path (colon-separated), as $MCPLAN_ROBOT_PATH")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    sweep.set_defaults(handler=run_sweep_command)

    report = commands.add_parser("sweep-report", help="feasibility map (PNG) and table (HTML) of a sweep's results")
    report.add_argument("out", help="results folder of `mcplan sweep`")
    report.set_defaults(handler=run_report_command)


def run_sweep_command(args: argparse.Namespace) -> int:
    from planner_core.sweep import load_sweep
    from planner_core.sweep.runner import run_sweep

    spec = load_sweep(args.file)
    previous = signal.signal(signal.SIGTERM, _exit_on_term)   # shut Ray down on `kill` too
    try:
        run = run_sweep(spec, args.out, workers=args.workers, threads=args.threads, address=args.address,
                        robot_path=args.robot_path, progress=not args.no_progress)
    finally:
        signal.signal(signal.SIGTERM, previous)
    counts = ", ".join(f"{count} {status}" for status, count in sorted(run.statuses.items()))
    print(f"{run.points} points ({run.resumed} already done, {run.ran} run on {run.workers} workers × {run.threads} "
          f"threads); {spec.stages[-1]}: {counts}; rows in {run.out / 'results.parquet'}")
    return 0


def _exit_on_term(signum, frame):
    sys.exit(128 + signum)


def run_report_command(args: argparse.Namespace) -> int:
    from planner_core.sweep.report import write_report

    written = write_report(args.out)
    for path in written:
        print(f"wrote {path}")
    return 0
