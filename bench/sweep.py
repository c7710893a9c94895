"""Sweep benchmark: points per minute with 1 and 2 workers, and a dynamic sweep against single runs.

    python bench/sweep.py [--rounds 2] [--out /tmp/mcplan-sweep-bench]      # the 10 × 5 kinematic sweep
    python bench/sweep.py --dynamic                                        # the 6-point dynamic sweep
    python bench/sweep.py --ceiling                                        # the same points in plain processes

Kinematic: environments/sweeps/g1_knee_knocker.sweep.toml (sill height 0.30-0.50 m × opening width
0.45-0.85 m, 50 points), run from scratch into a fresh folder with 1 worker, then 2 workers,
alternately `rounds` times, on one local Ray started first (its start-up, ~4 s, is not counted; each
run's workers load G1 themselves, which is). Prints each run's wall time and points per minute,
the median ratio 2 workers / 1, whether every run's rows are identical (wall times and worker
aside), the load average, the per-point plan time inside the workers against a cold `mcplan plan`
of one point in a fresh process, and writes the map of the last run (`mcplan sweep-report`).

On a shared machine the wall ratio measures the other users as much as the sweep, so every run
also prints where its time went, from CPU clocks: `point_cpu_s` (the points' CPU seconds in the
workers, summed; equal for 1 and 2 workers when nothing oversubscribes the cores), `cpu_share`
(points' CPU / points' wall in the workers: the share of a core a worker got while planning),
`driver_cpu_s` (this process over the run: building and writing the points' files, storing rows,
Ray's client), `outside_points_s` (run wall − points' wall per worker: start-up, waits, the tail) and
`start_cpu_s` (a fresh worker's imports and G1 with its reach polytopes, measured once),
`ray_daemons_cpu_s` (raylet and gcs_server over the run). From the 2-worker run (one thread per
worker; the default 1-worker run has two OpenBLAS threads, which plan a point on 1.24 cores at load
1.3: against that baseline two workers can give at most ~1.6×; `--one-worker-threads 1` compares one
worker on one thread), `quiet_ratio` is the ratio the same CPU work gives on two idle cores, counting
driver, daemons and start-up as serial (an upper bound on them): (serial + points) / (serial + points / 2 + one mean point for the tail).

Ceiling (`--ceiling`): what this machine gives two independent processes on the same work, with no
Ray, driver or start-up in the figure: the 50 points planned by a PointWorker in one process, then by
two processes at once (even and odd points), `rounds` times alternately, each process timing only
its points (its imports and G1 loaded before its clock starts). Prints each run's points wall and CPU
and the median ratio one / two, the most the sweep's 2-worker / 1-worker ratio can reach here.

Dynamic: environments/sweeps/g1_knee_knocker_dynamic.sweep.toml (6 points) on 2 workers × 1 thread,
then each point planned alone here (plan_kinematic, plan_dynamic with the point's options on the
workers' one thread, verify_dynamic): statuses and iteration counts side by side.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from planner_core.sweep import load_sweep  # noqa: E402
from planner_core.sweep.report import write_report  # noqa: E402
from planner_core.sweep.results import comparable_rows, read_results  # noqa: E402
from planner_core.sweep.runner import ray_session, run_sweep  # noqa: E402

SWEEPS = ROOT / "environments" / "sweeps"


def cold_plan_seconds(sequence: Path) -> float:
    """Wall time of `mcplan plan` on one point's files in a fresh process (imports, G1, plan, checks)."""
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "workbench.cli", "plan", str(sequence)], cwd=ROOT, capture_output=True, check=False)
    return time.perf_counter() - started


def worker_start_cpu_s() -> float:
    """CPU seconds of what a fresh sweep worker does before its first point: imports, G1, reach polytopes."""
    code = ("import time; from planner_core.sweep.worker import PointWorker; "
            "PointWorker(('kinematic',), None, 1, ('g1',)); print(time.process_time())")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    return float(done.stdout.split()[-1])


def ray_cpu_s() -> float:
    """CPU seconds so far of the Ray daemons this process started (raylet, gcs_server)."""
    total, tick = 0.0, os.sysconf("SC_CLK_TCK")
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            name, rest = stat.read_text().rsplit(")", 1)
        except OSError:
            continue
        fields = rest.split()
        if name.split("(", 1)[1] in ("raylet", "gcs_server") and int(fields[1]) == os.getpid():
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def accounting(folder: Path, workers: int, wall: float, driver_cpu: float, ray_cpu: float, start_cpu: float) -> dict:
    """Where a run's time went (see the module's docstring)."""
    table = read_results(folder).to_pylist()
    cpu = sum(row["kinematic.cpu_seconds"] for row in table)
    busy = sum(row["kinematic.seconds"] for row in table)
    return {"point_cpu_s": round(cpu, 1), "point_wall_s": round(busy, 1), "cpu_share": round(cpu / busy, 2),
            "driver_cpu_s": round(driver_cpu, 1), "ray_daemons_cpu_s": round(ray_cpu, 1),
            "outside_points_s": round(wall - busy / workers, 1), "start_cpu_s": round(start_cpu, 2),
            "serial_cpu_s": round(driver_cpu + ray_cpu + start_cpu, 1), "points_n": len(table)}


def quiet_ratio(two: dict) -> float:
    """2 workers / 1 on two idle cores for the CPU work of a 2-worker run (see the module's docstring)."""
    serial, cpu = two["serial_cpu_s"], two["point_cpu_s"]
    return (serial + cpu) / (serial + cpu / 2 + cpu / two["points_n"])


def bench_kinematic(rounds: int, out: Path, one_threads: int | None = None) -> dict:
    spec = load_sweep(SWEEPS / "g1_knee_knocker.sweep.toml")
    runs, reference, identical = [], None, True
    load_before = os.getloadavg()
    start_cpu = worker_start_cpu_s()
    with ray_session(None, 2):
        for r in range(rounds):
            for workers in (1, 2):
                folder = out / f"kinematic-{workers}w-{r}"
                shutil.rmtree(folder, ignore_errors=True)
                started, driver, daemons = time.perf_counter(), time.process_time(), ray_cpu_s()
                run = run_sweep(spec, folder, workers=workers, threads=one_threads if workers == 1 else None, progress=False)
                wall, driver = time.perf_counter() - started, time.process_time() - driver
                daemons = ray_cpu_s() - daemons
                rows = comparable_rows(folder, spec)
                reference = reference or rows
                identical &= rows == reference
                runs.append({"workers": workers, "threads": run.threads, "points": run.ran, "wall_s": round(wall, 2),
                             "points_per_min": round(60.0 * run.ran / wall, 1), "load": round(os.getloadavg()[0], 2),
                             **accounting(folder, workers, wall, driver, daemons, start_cpu)})
                print(json.dumps(runs[-1]), flush=True)
    last = out / f"kinematic-2w-{rounds - 1}"
    write_report(last)
    table = read_results(last).to_pylist()
    ratios = [b["points_per_min"] / a["points_per_min"] for a, b in zip(runs[::2], runs[1::2])]
    quiet = [quiet_ratio(b) for b in runs[1::2]]
    feasible = next(row for row in table if row["kinematic.status"] == "feasible")
    cold = [cold_plan_seconds(last / "points" / feasible["point"] / "sequence.seq.toml") for _ in range(3)]
    statuses: dict = {}
    for row in table:
        key = row["kinematic.status"] if row["kinematic.status"] == "feasible" else row["kinematic.reason"]
        statuses[key] = statuses.get(key, 0) + 1
    return {
        "runs": runs, "ratio_2_over_1": [round(x, 2) for x in ratios], "median_ratio": round(statistics.median(ratios), 2),
        "quiet_ratio": [round(x, 2) for x in quiet], "rows_identical": identical, "outcomes": statuses, "load_before": [round(x, 2) for x in load_before],
        "worker_point_s_median": round(statistics.median(row["kinematic.seconds"] for row in table), 3),
        "cold_mcplan_plan_s_median": round(statistics.median(cold), 2), "map": str(last / "feasibility.png"),
    }


CEILING_CODE = """
import json, sys, time
from pathlib import Path
from planner_core.sweep import load_sweep
from planner_core.sweep.points import build_inputs, design_points, write_inputs
from planner_core.sweep.worker import PointWorker
out, part, step = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
spec = load_sweep(Path(sys.argv[4]))
inputs = [build_inputs(spec, p, out, {}) for p in design_points(spec)][part::step]
for item in inputs:
    write_inputs(item)
worker = PointWorker(("kinematic",), None, 1, ("g1",))
sys.stdout.write("ready\\n"); sys.stdout.flush(); sys.stdin.readline()
wall, cpu = time.perf_counter(), time.process_time()
for item in inputs:
    worker.run(item)
print(json.dumps({"points": len(inputs), "wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu}))
"""


def plain_processes(out: Path, processes: int) -> dict:
    """The sweep's points split over `processes` plain processes started together (see --ceiling);
    the clocks start once every process has loaded G1."""
    folder = out / f"ceiling-{processes}"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    children = [subprocess.Popen([sys.executable, "-c", CEILING_CODE, str(folder), str(k), str(processes),
                                  str(SWEEPS / "g1_knee_knocker.sweep.toml")], cwd=ROOT, env=env, text=True,
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE) for k in range(processes)]
    for child in children:
        assert child.stdout.readline().strip() == "ready"
    for child in children:
        child.stdin.write("go\n")
        child.stdin.flush()
    results = [json.loads(child.communicate()[0].strip().splitlines()[-1]) for child in children]
    return {"processes": processes, "points_wall_s": round(max(r["wall_s"] for r in results), 2),
            "points_cpu_s": round(sum(r["cpu_s"] for r in results), 2), "load": round(os.getloadavg()[0], 2)}


def bench_ceiling(rounds: int, out: Path) -> dict:
    runs = []
    for _ in range(rounds):
        for processes in (1, 2):
            runs.append(plain_processes(out, processes))
            print(json.dumps(runs[-1]), flush=True)
    ratios = [a["points_wall_s"] / b["points_wall_s"] for a, b in zip(runs[::2], runs[1::2])]
    return {"runs": runs, "ratio_1_over_2": [round(x, 2) for x in ratios], "median_ratio": round(statistics.median(ratios), 2)}


def single_dynamic(folder: Path, dynamic_settings, threads: int) -> dict:
    """One point planned alone, in this process, on `threads` threads (the sweep's workers' count:
    the paired line search of 2 threads rounds differently from 1, see `solver.threads`)."""
    from planner_core.dynamic import DynamicOptions, plan_dynamic
    from planner_core.errors import PlannerError
    from planner_core.kinematic import plan_kinematic
    from planner_core.robot import load_robot
    from planner_core.scene import load_scene
    from planner_core.sequence import load_sequence
    from planner_core.sweep.points import apply_dynamic
    from planner_core.verify_dynamic import contact_targets, verify_dynamic

    scene = load_scene(folder / "environment.toml")
    robot = load_robot("g1")
    sequence = load_sequence(folder / "sequence.seq.toml", scene, robot)
    try:
        kinematic = plan_kinematic(scene, robot, sequence)
    except PlannerError as error:
        return {"status": f"kinematic {type(error).__name__}"}
    options = apply_dynamic(DynamicOptions.for_robot(robot), dynamic_settings).updated({"solver.threads": threads})
    plan = plan_dynamic(kinematic, robot, scene, options=options)
    if plan.report.status != "converged":
        return {"status": "solver_failure", "iterations": plan.report.iterations}
    report = verify_dynamic(plan, robot, scene, targets=contact_targets(kinematic))
    return {"status": "feasible" if report.passed else "check_failed", "iterations": plan.report.iterations,
            "failed": [f"{c.name} {c.frame}".strip() for c in report.failed]}


def bench_dynamic(out: Path) -> dict:
    from planner_core.sweep.points import build_inputs, design_points

    spec = load_sweep(SWEEPS / "g1_knee_knocker_dynamic.sweep.toml")
    folder = out / "dynamic"
    shutil.rmtree(folder, ignore_errors=True)
    started = time.perf_counter()
    run = run_sweep(spec, folder, workers=2, progress=False)
    wall = time.perf_counter() - started
    rows = read_results(folder).to_pylist()
    points = {p.id: build_inputs(spec, p, folder.resolve(), {}) for p in design_points(spec)}
    compared = []
    for row in rows:
        alone = single_dynamic(folder / "points" / row["point"], points[row["point"]].dynamic, run.threads)
        sweep_status = row["dynamic.status"] if row["kinematic.status"] == "feasible" else f"kinematic {row['kinematic.status']}"
        compared.append({"point": row["point"], **{p.name: row[p.name] for p in spec.parameters},
                         "sweep": sweep_status, "sweep_reason": row["dynamic.reason"],
                         "sweep_iterations": row.get("dynamic.iterations"), "alone": alone["status"],
                         "alone_iterations": alone.get("iterations"), "alone_failed": alone.get("failed", [])})
        print(json.dumps(compared[-1]), flush=True)
    write_report(folder)
    return {"wall_s": round(wall, 1), "workers": run.workers, "threads": run.threads, "points": compared,
            "statuses_match": all(c["sweep"] == c["alone"] for c in compared), "load": round(os.getloadavg()[0], 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=2, help="1-worker/2-worker pairs of the kinematic sweep")
    parser.add_argument("--dynamic", action="store_true", help="run the dynamic 6-point sweep instead")
    parser.add_argument("--ceiling", action="store_true", help="the points in 1 then 2 plain processes, without Ray")
    parser.add_argument("--one-worker-threads", type=int, default=None,
                        help="threads of the 1-worker runs (default: all CPUs, as `mcplan sweep --workers 1` gives)")
    parser.add_argument("--out", default="/tmp/mcplan-sweep-bench", help="where the results folders go")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.ceiling:
        result = bench_ceiling(args.rounds, out)
    else:
        result = bench_dynamic(out) if args.dynamic else bench_kinematic(args.rounds, out, args.one_worker_threads)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
