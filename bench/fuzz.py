"""Mutated input files through the loaders and the kinematic stage: no traceback, no hang, no wrong plan.

Starts from the packaged knee-knocker environment, G1's sequence through it and G1's robot profile,
and writes N mutated copies (`--count`, 2,000 by default; deterministic for a `--seed`):

- the listed kinds (`LISTED`): inputs that must be refused, each with the field that must be named;
- structured mutations: one field of the parsed file replaced by a hostile value (NaN, ±inf, 1e300,
  5e-324, 2^63, a 100 kB string, a list, a table, "/dev/zero", ...), deleted, duplicated or joined by
  an unknown sibling;
- text mutations: flipped, inserted or cut bytes, Latin-1, binary, 3,000-deep tables, 2 MB files.

An environment, sequence or robot profile that loads is planned (`plan_kinematic`; a profile plans G1's
crossing in its place, after its dynamic-stage defaults, `DynamicOptions.for_robot`) and checked
(`verify_kinematic`, with the reach polytopes the profile gives). Each input
runs in a worker process (bench/fuzz_pool.py) that times it itself: a hang is an input that took more
than 30 CPU seconds, or no answer within 300 wall seconds (the worker is killed); more than 30 wall
seconds but fewer CPU seconds is listed as slow under load, not as a hang. Printed: outcomes per file kind, tracebacks, hangs,
crashes, wrongly accepted listed inputs, plans returned that fail a check, and the share of
SpecErrors raised for the mutated file that name the mutated field (exactly, or a field inside it).

    python -m bench.fuzz [--count 2000] [--workers 2] [--seed 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import random
import sys
import tempfile
import time
import tomllib
from collections import Counter
from pathlib import Path

import tomlkit

from bench.fuzz_pool import serve, run_pool

ROOT = Path(__file__).resolve().parents[1]
BASE = {"env": ROOT / "environments/knee_knocker.toml",
        "seq": ROOT / "environments/sequences/g1_knee_knocker.seq.toml",
        "robot": ROOT / "robots/g1.toml"}
NAMES = {"env": "scene.toml", "seq": "case.seq.toml", "robot": "robot.toml"}
TIMEOUT_S = 30.0      # CPU seconds one input may take
KILL_AFTER_S = 300.0  # wall seconds after which a worker is killed (a hang on any machine load)
HOSTILE = [math.nan, math.inf, -math.inf, 1e300, -1e300, 5e-324, 0, -1, 2 ** 63, -2 ** 63, 1e9, 1e-9, 0.0, -0.5,
           1_000_000, "", "x" * 100_000, "auto", [], {}, True, [1e300] * 3, [0, 0], [[[[1]]]], {"a": 1},
           "/dev/zero", "/tmp/", "../../../etc/passwd", "root_joint"]


def toml_text(table: dict) -> str:
    return tomlkit.dumps(table)


# ------------------------------------------------------------------ paths into a table
def field_name(path) -> str:
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def nodes(value, path=()):
    """Every (path, value) below the root (containers included)."""
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in items:
        yield path + (key,), child
        yield from nodes(child, path + (key,))


def parent_of(table, path):
    for part in path[:-1]:
        table = table[part]
    return table


def expected_field(table, path) -> str:
    """The field a loader should name for a change at `path`: indices into a list of numbers (or
    strings) name the list."""
    while path and isinstance(path[-1], int) and not isinstance(parent_of(table, path)[path[-1]], dict):
        path = path[:-1]
    return field_name(path)


# ------------------------------------------------------------------ cases
def case(kind, name, text, field=None, listed=False, encoding="utf-8"):
    """One input: its file kind, a name, its text (written in `encoding`: "latin-1" keeps bytes as they
    are), the field a refusal must name (None: any) and whether it is a listed kind."""
    return {"kind": kind, "name": name, "text": text, "field": field, "listed": listed, "encoding": encoding}


def with_change(kind, name, path, value, field=None):
    table = copy.deepcopy(BASE_TABLES[kind])
    parent = table
    for part in path[:-1]:
        parent = parent.setdefault(part, {}) if isinstance(parent, dict) else parent[part]
    if isinstance(parent, list) and path[-1] == len(parent):
        parent.append(value)
    else:
        parent[path[-1]] = value
    return case(kind, name, toml_text(table), field or expected_field(table, path), listed=True)


def flat_polytope():
    return {"name": "sheet", "kind": "polytope",
            "vertices": [[1.0, -0.5, 0.5], [1.2, -0.5, 0.5], [1.0, 0.5, 0.5], [1.2, 0.5, 0.5000001]]}


def deep_text(depth=3000) -> str:
    return "name = " + "{a = " * depth + "1" + "}" * depth + "\n"


def listed_cases() -> list[dict]:
    """The inputs of issue 23 that must be refused, and the field each must name."""
    env, seq, robot = (BASE_TABLES[k] for k in ("env", "seq", "robot"))
    cases = [with_change("seq", f"duration={v!r}", ("segments", 0, "duration"), v)
             for v in (5e-324, 2 ** 63, 1e300, 1e9, 1e-9, math.nan, -1.0, 0)]
    cases += [with_change("seq", f"environment={v}", ("environment",), v) for v in ("/dev/zero", "/tmp/")]
    cases += [with_change("seq", "robot=100kB", ("robot",), "r" * 100_000),
              with_change("seq", "start xy at the edge", ("start",), {"xy": [0.0, 0.79], "yaw": 0.0}, "start.xy")]
    for key, value in (("description", 3), ("description", [1]), ("description", {"a": 1}), ("name", 7)):
        cases += [with_change(kind, f"{key}={value!r}", (key,), value) for kind in ("env", "seq", "robot")]
    surfaces = len(env["surfaces"])
    cases += [
        with_change("env", "domain.upper=1e300", ("domain", "upper"), [1e300] * 3),
        with_change("env", "domain.upper z=1e-9", ("domain", "upper"), env["domain"]["upper"][:2] + [1e-9]),
        with_change("env", "second ground", ("surfaces", surfaces), dict(env["surfaces"][0]), f"surfaces[{surfaces}].name"),
        with_change("env", "surface point 1e300", ("surfaces", 1, "point"), [1e300] * 3),
        with_change("env", "surface normal 1e300", ("surfaces", 1, "normal"), [1e300, 0.0, 1e300]),
        with_change("env", "near-flat polytope", ("obstacles", len(env["obstacles"])), flat_polytope(),
                    f"obstacles[{len(env['obstacles'])}].vertices"),
        with_change("env", "start xy at the edge", ("start", "xy"), [0.0, 0.79]),
        with_change("robot", "reach.samples=1e9", ("reach", "samples"), 10 ** 9),
        with_change("robot", "reach.planes=2^63", ("reach", "planes"), 2 ** 63),
        with_change("robot", "frames.T=root_joint", ("frames", "T"), "root_joint"),
    ]
    for key, value in (("dt", math.nan), ("max_iterations", -1), ("threads", 1_000_000), ("default_friction", -0.5),
                       ("collision_margin", -math.inf), ("dt", 1e308)):
        cases.append(with_change("robot", f"dynamic_options.{key}={value}", ("dynamic_options", key), value))
    for kind in ("env", "seq", "robot"):
        text = BASE[kind].read_text()
        cases += [case(kind, "binary", bytes(range(256)).decode("latin-1"), "<file>", True, "latin-1"),
                  case(kind, "latin-1", BASE[kind].read_bytes().replace(b"=", b'= "\xe9" #', 1).decode("latin-1"),
                       "<file>", True, "latin-1"),
                  case(kind, "3000-deep", deep_text(), "<file>", True),
                  case(kind, "2 MB", text + "#" * (2 << 20), "<file>", True)]
    return cases


def structured_case(rng: random.Random, kind: str) -> dict:
    """One field of the parsed file replaced, deleted, duplicated (a list item) or joined by an
    unknown sibling; the field a refusal must name is worked out on the unchanged table."""
    base = BASE_TABLES[kind]
    table = copy.deepcopy(base)
    path, value = rng.choice(list(nodes(table)))
    parent = parent_of(table, path)
    operator = rng.random()
    if operator < 0.7:
        replacement = rng.choice(HOSTILE)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and rng.random() < 0.3:
            replacement = value * rng.choice([-1, 1e6, 1e-6, 1e30])
        parent[path[-1]] = copy.deepcopy(replacement)
        name, field = f"{field_name(path)} = {repr(replacement)[:30]}", expected_field(base, path)
    elif operator < 0.8:
        del parent[path[-1]]
        field = expected_field(base, path) if isinstance(path[-1], str) else expected_field(base, path[:-1])
        name = f"del {field_name(path)}"
    elif operator < 0.9 and isinstance(parent, list):
        parent.insert(path[-1], copy.deepcopy(value))
        name, field = f"dup {field_name(path)}", expected_field(base, path[:-1])
    else:
        holder = value if isinstance(value, dict) else (parent if isinstance(parent, dict) else table)
        holder["unknown_field"] = 1
        path = (path if holder is value else path[:-1] if holder is parent else ()) + ("unknown_field",)
        name = field = field_name(path)
    return case(kind, name, toml_text(table), field)


def text_case(rng: random.Random, kind: str) -> dict:
    data = bytearray(BASE[kind].read_bytes())
    operator = rng.randrange(3)
    for _ in range(rng.randint(1, 6)):
        at = rng.randrange(len(data))
        if operator == 0:
            data[at] = rng.randrange(256)
        elif operator == 1:
            data[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        else:
            del data[at:at + rng.randint(1, 40)]
    return case(kind, ("flip", "insert", "cut")[operator], data.decode("latin-1"), encoding="latin-1")


def all_cases(count: int, seed: int, kinds=("env", "env", "seq", "seq", "robot")) -> list[dict]:
    """The listed cases, then mutations of files of `kinds` (drawn uniformly from the tuple) up to `count`."""
    rng = random.Random(seed)
    cases = listed_cases()
    while len(cases) < count:
        kind = rng.choice(kinds)
        cases.append(structured_case(rng, kind) if rng.random() < 0.8 else text_case(rng, kind))
    return cases


BASE_TABLES = {kind: tomllib.loads(path.read_text()) for kind, path in BASE.items()}


# ------------------------------------------------------------------ running one case (worker side)
def run_case(item: dict, folder: Path, cache: dict) -> dict:
    from planner_core.dynamic.options import DynamicOptions
    from planner_core.errors import PlannerError, SpecError
    from planner_core.kinematic import plan_kinematic
    from planner_core.reach import reach_polytopes
    from planner_core.robot import load_robot
    from planner_core.scene import load_scene
    from planner_core.sequence import load_sequence
    from planner_core.verify import verify_kinematic

    path = folder / NAMES[item["kind"]]
    path.write_bytes(item["text"].encode(item["encoding"]))
    outcome = {"where": str(path)}
    try:
        scene, robot = cache["scene"], cache["robot"]
        if item["kind"] == "robot":   # G1's crossing planned with the mutated profile
            robot = load_robot(path)
            DynamicOptions.for_robot(robot)
            sequence_path = folder / "robot.seq.toml"
            sequence_path.write_text(toml_text(dict(BASE_TABLES["seq"], robot=str(path))))
            sequence = load_sequence(sequence_path, scene, robot)
        elif item["kind"] == "env":
            scene = load_scene(path)
            table = dict(BASE_TABLES["seq"], environment=str(path))
            sequence_path = folder / "base.seq.toml"
            sequence_path.write_text(toml_text(table))
            sequence = load_sequence(sequence_path, scene, robot)
        else:
            from planner_core.inputs import read_inputs
            from planner_core.sequence import parse_sequence

            parsed = parse_sequence(path)
            if parsed.environment == "knee_knocker" and parsed.robot == "g1":
                sequence = load_sequence(path, scene, robot)   # the cached ones: same files
            else:
                inputs = read_inputs(path)
                scene, robot, sequence = inputs.scene, inputs.robot, inputs.sequence
        plan = plan_kinematic(scene, robot, sequence)
        report = verify_kinematic(plan, scene, robot, cache["reach"] if robot is cache["robot"] else reach_polytopes(robot))
        outcome["result"] = "accepted" if report.passed else "wrong plan"
        outcome["failed"] = len(report.failed)
    except SpecError as error:
        outcome.update(result="PlannerError", error="SpecError", field=error.field, error_where=error.where,
                       message=str(error)[:300])
    except PlannerError as error:
        outcome.update(result="PlannerError", error=type(error).__name__, message=str(error)[:300])
    except Exception as error:   # noqa: BLE001 - what the fuzzer looks for
        import traceback

        outcome.update(result="traceback", error=type(error).__name__, message=traceback.format_exc()[-1500:])
    return outcome


def parse_g1_once() -> None:
    """The worker parses G1's URDF (example-robot-data) once and hands each load_robot a copy: the
    rest of every mutated profile is read for real (an unchanged `model` field loads the same model)."""
    import pinocchio as pin

    from planner_core.robot import profile
    from planner_core.robot.model_files import LoadedModel

    real, memo = profile.load_model, {}

    def load_model(root, path, search_path):
        if root.table.get("model") != "example-robot-data:g1" or root.has("urdf") or root.has("package_dirs"):
            return real(root, path, search_path)
        if not memo:
            memo["g1"] = real(root, path, search_path)
        kept = memo["g1"]
        return LoadedModel(pin.Model(kept.model), kept.collision.copy(), kept.visual.copy(), kept.files)

    profile.load_model = load_model


def setup() -> dict:
    """A worker's state: G1 and the knee-knocker scene loaded once, the stages imported."""
    import planner_core.kinematic  # noqa: F401 - imported before the first input is timed
    import planner_core.verify  # noqa: F401
    from planner_core.robot import load_robot
    from planner_core.scene import load_scene

    parse_g1_once()
    folder = tempfile.mkdtemp(prefix="fuzz-")
    from planner_core.reach import reach_polytopes

    robot = load_robot("g1")
    return {"robot": robot, "reach": reach_polytopes(robot), "scene": load_scene("knee_knocker"), "folder": Path(folder)}


def worker(connection) -> None:
    serve(connection, setup, lambda item, cache: run_case(item, cache["folder"], cache))


def classify(outcome: dict | None) -> dict | None:
    """A hang is an input whose own CPU time passed `TIMEOUT_S`, or one killed after `KILL_AFTER_S`
    wall seconds; past `TIMEOUT_S` of wall time but not of CPU time is "slow" (a loaded machine)."""
    if outcome is None or outcome["result"] in ("hang", "crash"):
        return outcome
    if outcome["cpu_s"] > TIMEOUT_S:
        return dict(outcome, result="hang", finished_as=outcome["result"])
    return dict(outcome, slow=outcome["seconds"] > TIMEOUT_S)


def names_field(item: dict, outcome: dict) -> bool:
    field = outcome.get("field", "")
    expected = item["field"]
    return field == expected or field.startswith(expected + ".") or field.startswith(expected + "[")


def summary(outcomes: list[dict | None]) -> dict:
    ran = [i for i, o in enumerate(outcomes) if o is not None]
    cases, results = [CASES[i] for i in ran], [outcomes[i] for i in ran]
    table = Counter((item["kind"], outcome["result"]) for item, outcome in zip(cases, results))
    bad = lambda result: [(c["kind"], c["name"], o.get("error"), o.get("message", "")[-400:])  # noqa: E731
                          for c, o in zip(cases, results) if o["result"] == result]
    wrongly = [(c["kind"], c["name"], o["result"]) for c, o in zip(cases, results)
               if c["listed"] and o["result"] in ("accepted", "wrong plan")]
    own = [(item, o) for item, o in zip(cases, results) if item["field"] and o.get("error") == "SpecError"
           and o.get("error_where") == o["where"]]
    exact = [names_field(item, o) for item, o in own]
    return {
        "inputs": len(results), "listed_inputs": sum(c["listed"] for c in cases), "per_kind": {f"{k}/{r}": n for (k, r), n in sorted(table.items())},
        "tracebacks": bad("traceback"), "hangs": bad("hang"), "crashes": bad("crash"),
        "wrongly_accepted_listed": wrongly, "wrong_plans": bad("wrong plan"),
        "spec_errors_for_the_mutated_file": len(own), "naming_the_mutated_field": sum(exact),
        "share_naming_the_field": sum(exact) / max(len(own), 1),
        "not_naming": [(item["name"], item["field"], o.get("field")) for (item, o), ok in zip(own, exact) if not ok][:40],
        "slow_under_load": [(c["kind"], c["name"], round(o["seconds"], 1), round(o["cpu_s"], 1))
                            for c, o in zip(cases, results) if o.get("slow")],
        "slowest_s": max((o.get("seconds", 0.0) for o in results), default=0.0),
        "slowest_cpu_s": max((o.get("cpu_s", 0.0) for o in results), default=0.0),
    }


def main() -> int:
    global CASES
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None)
    parser.add_argument("--kinds", nargs="+", choices=("env", "seq", "robot"), default=None,
                        help="mutate only these files (default: environments and sequences twice as often as robots)")
    parser.add_argument("--budget-s", type=float, default=math.inf, help="start no input after this many seconds")
    args = parser.parse_args()
    CASES = all_cases(args.count, args.seed, *([tuple(args.kinds)] if args.kinds else []))
    started = time.perf_counter()
    results = [classify(o) for o in run_pool(CASES, worker, args.workers, KILL_AFTER_S, args.budget_s)]
    report = summary(results)
    report["wall_s"] = time.perf_counter() - started
    for key in ("inputs", "listed_inputs", "per_kind", "spec_errors_for_the_mutated_file", "naming_the_mutated_field", "share_naming_the_field",
                "slowest_s", "slowest_cpu_s", "wall_s"):
        print(f"{key}: {report[key]}")
    for key in ("tracebacks", "hangs", "crashes", "wrongly_accepted_listed", "wrong_plans", "not_naming", "slow_under_load"):
        print(f"{key}: {len(report[key])}")
        for entry in report[key][:40]:
            print("   ", entry)
    if args.json:
        Path(args.json).write_text(json.dumps({"report": report, "cases": [dict(c, text=c["text"][:200]) for c in CASES],
                                               "results": results}, default=str))
    clean = report["inputs"] == len(CASES) and not (report["tracebacks"] or report["hangs"] or report["crashes"] or report["wrongly_accepted_listed"]
                 or report["wrong_plans"]) and report["share_naming_the_field"] >= 0.95
    return 0 if clean else 1


CASES: list[dict] = []

if __name__ == "__main__":
    sys.exit(main())
