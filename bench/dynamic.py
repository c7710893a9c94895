"""Dynamic-stage benchmark: the knee-knocker crossing of G1, Valkyrie and ergoCub (and Talos on request),
one table per robot.

    python bench/dynamic.py [--robots g1 valkyrie ergocub talos] [--robot-path P]
                            [--guess static|ik|best] [--json out.json] [--synthetic]
                            [--option NAME=VALUE ...]

For each robot: plan_kinematic on environments/sequences/<robot>_knee_knocker.seq.toml, then
plan_dynamic (wall time measured around it), then planner_core.verify_dynamic with the Bézier targets of
every contact frame at the end of its segment. Bars (issues "Dynamic stage" and "Real contacts"): converged; |tau| <= 0.9 limit;
friction beyond 0.8 mu <= 1e-3 (x body weight); joint limits; no foot slip (<= 1 cm/s); every link not in
contact >= 1 cm from the obstacles; the visual meshes' hulls <= 5 mm inside an obstacle or the floor; every
force-carrying hand <= 1 cm from what it pushes on, its contact patch on the surface and facing it; a
holding hand's normal force >= 5 N;
base and both feet beyond the sill at the end, standing on both feet; contact frames within 3 cm of their
Bézier targets; wall time <= 10 s (G1, Valkyrie) or <= 20 s (ergoCub; Talos has none). Two rows go
beyond the issue's list: contacts hold (drift <= 1 cm from where a contact began, soles within 1 cm and 0.05 rad of their surface)
and every check of verify_dynamic. Before each robot's solve a fixed workload is timed (machine_reference_ms):
wall / reference compares runs made in different windows of this shared machine.

Options are each robot's defaults (DynamicOptions.for_robot: the profile's [dynamic_weights],
dynamic_locked_joints and [dynamic_options]). --option overrides one option by its dotted name, with a
JSON value (--option solver.max_iterations=60 --option solver.method='"fddp"' --option weights.cop=3e6),
for experiments; the bars are always those of the issue.

--synthetic replaces the kinematic plan by planner_core.dynamic.synthetic (a backward step), to time
the stage on a problem that does not depend on the kinematic planner.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from planner_core.dynamic import DynamicOptions, plan_dynamic  # noqa: E402
from planner_core.robot import load_robot  # noqa: E402
from planner_core.scene import load_scene  # noqa: E402
from planner_core.verify_dynamic import contact_targets, verify_dynamic  # noqa: E402

TIME_BAR = {"g1": 10.0, "valkyrie": 10.0, "ergocub": 20.0}


def kinematic_plan(name: str, robot, scene, synthetic: bool, workdir: Path):
    if synthetic:
        from planner_core.dynamic.synthetic import step_sequence_toml, synthetic_plan

        path = workdir / f"{name}_step.seq.toml"
        path.write_text(step_sequence_toml(robot, scene, step=-0.12))
        return synthetic_plan(path, scene, robot)
    from planner_core.kinematic import plan_kinematic
    from planner_core.sequence import load_sequence

    sequence = load_sequence(ROOT / "environments" / "sequences" / f"{name}_knee_knocker.seq.toml", scene, robot)
    return plan_kinematic(scene, robot, sequence)


def machine_reference_ms(robot, repeats: int = 5) -> float:
    """Median time (ms) of a fixed workload like the solver's, just before a robot's run: 300 calls of
    Pinocchio's ABA derivatives on the robot at its standing pose, one thread. The wall times of this
    shared machine vary by 1.3-1.4x within an hour; wall / reference compares runs across windows."""
    import numpy as np
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    q, v, tau = np.asarray(robot.q0, dtype=float), np.zeros(model.nv), np.zeros(model.nv)
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        for _ in range(300):
            pin.computeABADerivatives(model, data, q, v, tau)
        times.append(time.perf_counter() - begin)
    return 1e3 * float(np.median(times))


def patch_row(verification, robot) -> tuple[str, bool, str]:
    """The hand patches' bar: on the surface and facing it; failed for a robot without patches (its
    hands touch at a frame held off the surface)."""
    if not robot.hand_patches:
        return ("patch on surface, facing", False, "no contact patches in the profile")
    height, angle = verification.check("patch_on_surface"), verification.check("palm_facing")
    return ("patch on surface, facing", height.passed and angle.passed,
            f"{1000 * height.value:.1f} mm, {math.degrees(angle.value):.1f} deg")


def run(name: str, robot_path: str | None, overrides: dict, synthetic: bool, workdir: Path) -> dict:
    robot = load_robot(name, search_path=robot_path)
    options = DynamicOptions.for_robot(robot, overrides)
    scene = load_scene("knee_knocker")
    kin = kinematic_plan(name, robot, scene, synthetic, workdir)
    reference = machine_reference_ms(robot)
    started = time.perf_counter()
    plan = plan_dynamic(kin, robot, scene, options)
    wall = time.perf_counter() - started
    targets = contact_targets(kin)
    verification = verify_dynamic(plan, robot, scene, targets=targets)
    r = plan.report
    check = verification.check
    bars = [
        ("converged", r.converged, f"{r.status}, {r.iterations} it, gap {r.gap:.1e}"),
        ("|tau| <= 0.9 limit", check("torque_limits").passed, f"max ratio {check('torque_limits').value:.3f}"),
        ("friction 0.8 mu <= 1e-3", check("friction").passed, f"{check('friction').value:.2e}"),
        ("joint limits", check("joint_limits").passed, f"{check('joint_limits').value:.2e} rad"),
        ("no slip <= 1 cm/s", check("no_slip").passed, f"{100 * check('no_slip').value:.2f} cm/s"),
        ("clearance >= 1 cm", check("clearance").passed, f"min distance {100 * check('clearance').value:.2f} cm ({check('clearance').detail.split(', ')[-1]})"),
        ("visual hulls <= 5 mm in", check("visual_depth").passed, f"max depth {1000 * check('visual_depth').value:.1f} mm ({check('visual_depth').detail.split(', ')[-1]})"),
        ("holding hands <= 1 cm off", check("hand_gap").passed, f"max gap {1000 * check('hand_gap').value:.1f} mm ({check('hand_gap').detail.split(', ')[-1]})"),
        patch_row(verification, robot),
        ("hand force >= 5 N", check("hand_normal_force").passed, f"least {check('hand_normal_force').value:.1f} N"),
        ("ends past sill", check("ends_past_obstacles").passed, ""),
        ("ends on both feet", check("ends_on_both_feet").passed, ""),
        ("targets <= 3 cm", check("contact_targets").passed if targets else True,
         f"max {100 * check('contact_targets').value:.2f} cm ({check('contact_targets').detail.split('worst ')[-1]})"
         if targets else "no contact targets"),
        ("RNEA (independent)", check("rnea_torque").passed and check("rnea_base").passed,
         f"{check('rnea_torque').value:.1e} N·m, base {check('rnea_base').value:.1e}"),
        ("CoP in 0.8 sole", check("centre_of_pressure").passed, f"{1000 * check('centre_of_pressure').value:.2f} mm"),
        ("contacts hold", all(check(n).passed for n in ("contact_drift", "sole_height", "sole_tilt")),
         f"drift {100 * check('contact_drift').value:.2f} cm, sole height {100 * check('sole_height').value:.2f} cm, "
         f"tilt {check('sole_tilt').value:.3f} rad"),
        ("every verify check", verification.passed,
         "all " + str(len(verification.checks)) if verification.passed else "failed: " + ", ".join(c.name for c in verification.failed)),
        (f"wall <= {TIME_BAR[name]:.0f} s" if name in TIME_BAR else "wall (no bar)", wall <= TIME_BAR.get(name, math.inf), f"{wall:.2f} s (solve {r.solve_seconds:.2f}, build {r.build_seconds:.2f}; "
                                                                   f"machine reference {reference:.1f} ms, wall / reference {1e3 * wall / reference:.0f})"),
    ]
    print(f"\n{name}  ({'synthetic step' if synthetic else 'knee-knocker'}, {r.knots} knots, "
          f"{r.collision_pairs} collision pairs, guess {r.initial_guess}; tried "
          + ", ".join(f"{g}: {v['status']} {v['iterations']} it {v['cost']:.4g} in {v['seconds']:.1f} s" for g, v in r.guesses.items()) + ")")
    print(f"  {'bar':24s} {'':5s} value")
    for label, passed, value in bars:
        print(f"  {label:24s} {'ok' if passed else 'FAIL':5s} {value}")
    print("  tracking (cm, rms/max): " + ", ".join(f"{f} {100 * t.rms:.1f}/{100 * t.max:.1f}" for f, t in r.tracking.items()))
    return {"robot": name, "wall_s": wall, "machine_reference_ms": reference, "report": r.to_json_dict(),
            "bars": {label: bool(passed) for label, passed, _ in bars},
            "verification": [list(row) for row in verification.rows()]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["g1", "valkyrie", "ergocub"])
    parser.add_argument("--robot-path", help="model search path of Valkyrie and ergoCub (default: $MCPLAN_ROBOT_PATH)")
    parser.add_argument("--guess", default=DynamicOptions().solver.initial_guess, choices=["static", "ik", "best"],
                        help="initial guess (default: the stage's own default)")
    parser.add_argument("--synthetic", action="store_true")
    parser.add_argument("--json")
    parser.add_argument("--option", action="append", default=[], metavar="NAME=VALUE")
    args = parser.parse_args(argv)
    import tempfile

    overrides = {"solver.initial_guess": args.guess}
    for item in args.option:
        key, _, value = item.partition("=")
        overrides[key] = json.loads(value)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.robots:
            results.append(run(name, args.robot_path, overrides, args.synthetic, Path(tmp)))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0 if all(all(r["bars"].values()) for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
