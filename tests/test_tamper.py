"""`mcplan check` against a tamper corpus: ≥ 100 plan files generated here, by code, from two real
plans of a short G1 step (a kinematic plan from plan_kinematic, and the dynamic stage's solution of
the same step). Every physically wrong plan must fail a check (exit 1) or be refused as unusable
(exit 2), every malformed one refused with a reason (exit 2); no traceback, none slower than 30 s.
The untouched plans pass (exit 0)."""

from __future__ import annotations

import copy
import json
import time
from collections import Counter

import pytest

from planner_core.check_plan import check_plan_file
from planner_core.dynamic import DynamicOptions, plan_dynamic
from planner_core.dynamic.synthetic import step_sequence_toml
from planner_core.errors import PlannerError
from planner_core.kinematic import plan_kinematic
from planner_core.plan_io import plan_to_dict
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence
from workbench.cli import main

DURATIONS = (0.6, 0.7, 0.6, 0.7, 0.6)
FRAMES = ("T", "LF", "RF", "LK", "RK", "LH", "RH")
TIME_LIMIT_S = 30.0


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    """(kinematic document, dynamic document): plan_kinematic's plan of a 5 cm step forward, without
    and with the dynamic stage's solution (both pass `mcplan check`)."""
    robot, scene = load_robot("g1"), load_scene("knee_knocker")
    path = tmp_path_factory.mktemp("tamper") / "step.seq.toml"
    path.write_text(step_sequence_toml(robot, scene, step=0.05, durations=DURATIONS, foot="RF"))
    kinematic = plan_kinematic(scene, robot, load_sequence(path, scene, robot))
    options = DynamicOptions().updated({"discretisation.dt": 0.05, "solver.max_iterations": 120, "solver.time_limit_s": 60.0,
                                        "model.locked_joints": robot.dynamic_locked_joints})
    dynamic = plan_dynamic(kinematic, robot, scene, options)
    return plan_to_dict(kinematic), plan_to_dict(kinematic, dynamic)


def outcome(document, folder, name="plan.json") -> tuple[str, str, float]:
    """('pass' | 'fail' | 'unusable', reason, seconds) of check_plan_file on `document` (a dict, or
    bytes written as they are)."""
    path = folder / name
    path.write_bytes(document if isinstance(document, bytes) else json.dumps(document).encode())
    started = time.perf_counter()
    try:
        result = check_plan_file(path)
    except PlannerError as error:
        return "unusable", str(error), time.perf_counter() - started
    failed = [f"{c.name} {c.frame}" for _, report in result.reports for c in report.failed]
    return ("fail" if failed else "pass"), "; ".join(failed), time.perf_counter() - started


# ------------------------------------------------------------------ tampers (name, change(document))
def frames(document):
    return document["kinematic"]["frames"]


def delete_piece(frame, index):
    def change(d):
        del frames(d)[frame][index]
    return change


def shift_piece(frame, index, offset):
    def change(d):
        piece = frames(d)[frame][index]
        piece["control_points"] = [[x + o for x, o in zip(p, offset)] for p in piece["control_points"]]
    return change


def bend_interior(frame, index, which, offset):
    def change(d):
        point = frames(d)[frame][index]["control_points"][which]
        point[2] += offset
    return change


def scale_time(factor):
    def change(d):
        for segment in d["sequence"]["segments"]:
            segment["duration"] *= factor
        for pieces in frames(d).values():
            for piece in pieces:
                piece["t0"] *= factor
                piece["t1"] *= factor
        if "dynamic" in d:
            d["dynamic"]["t"] = [t * factor for t in d["dynamic"]["t"]]
            for span in d["dynamic"]["contacts"]:
                span["t0"] *= factor
                span["t1"] *= factor
    return change


def set_at(keys, value):
    def change(d):
        target = d
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = copy.deepcopy(value)
    return change


def delete_at(keys):
    def change(d):
        target = d
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]
    return change


def kinematic_tampers(document) -> list:
    """(name, change, expected): expected 'fail' (a check must fail) or 'unusable'."""
    cases = []
    for frame in FRAMES:
        count = len(frames(document)[frame])
        for index in range(count):
            if count > 1:
                cases.append((f"delete {frame}[{index}]", delete_piece(frame, index), "rejected"))
            cases.append((f"shift {frame}[{index}] 2 cm", shift_piece(frame, index, (0.02, 0.0, 0.0)), "rejected"))
        if count > 1:
            cases.append((f"bend {frame}[0] point -2", bend_interior(frame, 0, -2, 0.01), "fail"))
            cases.append((f"bend {frame}[1] point 1", bend_interior(frame, 1, 1, 0.01), "fail"))
    cases += [(f"time x{f}", scale_time(f), "rejected") for f in (0.01, 0.05, 0.2)]
    cases += [("robot label valkyrie", set_at(["robot"], "valkyrie"), "fail"),
              ("environment label duck_beam", set_at(["environment"], "duck_beam"), "fail"),
              ("sequence environment duck_beam", set_at(["sequence", "environment"], "duck_beam"), "rejected"),
              ("LF into the sill", shift_piece("LF", 0, (0.4, 0.0, 0.0)), "rejected")]
    malformed = [[], None, "x", 1e308, {"a": 1}, -1, True]
    for keys in (["regions"], ["kinematic"], ["kinematic", "frames"], ["kinematic", "frames", "LF"], ["sequence"],
                 ["regions", 0], ["regions", 0, "A"], ["kinematic", "frames", "LF", 0],
                 ["kinematic", "frames", "LF", 0, "control_points"], ["kinematic", "frames", "LF", 0, "region"],
                 ["kinematic", "frames", "LF", 0, "t1"], ["robot"], ["version"]):
        cases += [(f"{'.'.join(map(str, keys))} = {value!r}", set_at(keys, value),
                   "fail" if keys == ["robot"] and isinstance(value, str) else "unusable") for value in malformed[:4]]
    cases += [(f"delete {key}", delete_at([key]), "unusable") for key in ("regions", "kinematic", "sequence", "robot")]
    cases += [("delete frame RH", delete_at(["kinematic", "frames", "RH"]), "unusable"),
              ("4000 control points", set_at(["kinematic", "frames", "LF", 0, "control_points"], [[0.0, 0.0, 0.0]] * 4000),
               "unusable"),
              ("region index 10^6", set_at(["kinematic", "frames", "LF", 0, "region"], 10 ** 6), "unusable"),
              ("region index -1", set_at(["kinematic", "frames", "LF", 0, "region"], -1), "unusable"),
              ("t1 before t0", set_at(["kinematic", "frames", "LF", 0, "t1"], -1.0), "unusable"),
              ("ragged A", set_at(["regions", 0, "A"], [[1, 0, 0], [1, 0]]), "unusable")]
    return cases


def dynamic_tampers(document) -> list:
    dynamic = document["dynamic"]
    knots = len(dynamic["t"])
    cases = []

    def limp(d):
        t = d["dynamic"]["t"]
        d["dynamic"]["contacts"] = [{"frame": f, "t0": x, "t1": x, "surface": "ground", "point": [0, 0, 0],
                                     "normal": [0, 0, 1], "mu": 1.0} for x in t for f in ("LF", "RF")]
        d["dynamic"]["tau"] = [[0.0] * len(row) for row in d["dynamic"]["tau"]]
        d["dynamic"]["v"] = [[0.0] * len(row) for row in d["dynamic"]["v"]]

    def scale(key, factor):
        def change(d):
            d["dynamic"][key] = [[x * factor for x in row] for row in d["dynamic"][key]]
        return change

    def knot(key, k, column, offset):
        def change(d):
            d["dynamic"][key][k][column] += offset
        return change

    def span_field(index, key, value):
        def change(d):
            d["dynamic"]["contacts"][index][key] = value
        return change

    cases += [("limp robot", limp, "fail"), ("mu 100", lambda d: [s.update(mu=100.0) for s in d["dynamic"]["contacts"]], "fail"),
              ("tau x1.5", scale("tau", 1.5), "fail"), ("tau x0", scale("tau", 0.0), "fail"), ("v x0", scale("v", 0.0), "fail"),
              ("forces x0", lambda d: d["dynamic"].update(forces={f: [[0.0] * len(r) for r in w] for f, w in
                                                                  d["dynamic"]["forces"].items()}), "fail"),
              ("span t0 +0.3 s", span_field(0, "t0", dynamic["contacts"][0]["t0"] + 0.3), "fail"),
              ("span surface", span_field(0, "surface", "sill_top"), "fail"),
              ("span deleted", lambda d: d["dynamic"]["contacts"].pop(), "fail"),
              ("t x1e6", lambda d: d["dynamic"].update(t=[x * 1e6 for x in d["dynamic"]["t"]]), "unusable"),
              ("t reversed", lambda d: d["dynamic"].update(t=d["dynamic"]["t"][::-1]), "unusable"),
              ("q short", lambda d: d["dynamic"]["q"].pop(), "unusable"),
              ("quaternion x2", lambda d: [row.__setitem__(6, 2 * row[6]) for row in d["dynamic"]["q"]], "unusable"),
              ("forces RH missing", lambda d: d["dynamic"]["forces"].pop("RH"), "unusable"),
              ("tau wrong width", lambda d: [row.pop() for row in d["dynamic"]["tau"]], "unusable"),
              ("dynamic = []", set_at(["dynamic"], []), "unusable"), ("dynamic = null", set_at(["dynamic"], None), "unusable"),
              ("contacts = null", set_at(["dynamic", "contacts"], None), "unusable"),
              ("contacts[0] = []", set_at(["dynamic", "contacts", 0], []), "unusable")]
    for k in (1, knots // 2, knots - 2):
        cases += [(f"q[{k}] base x +5 cm", knot("q", k, 0, 0.05), "fail"),
                  (f"v[{k}] joint +1 rad/s", knot("v", k, 10, 1.0), "fail"),
                  (f"tau[{k}] +5 N m", knot("tau", k, 3, 5.0), "fail")]
    return cases


def run_corpus(base, cases, folder) -> list:
    results = []
    for name, change, expected in cases:
        document = copy.deepcopy(base)
        change(document)
        results.append((name, expected) + outcome(document, folder))
    return results


def assert_rejected(results):
    wrong = [(name, expected, got, reason[:120]) for name, expected, got, reason, _ in results
             if got == "pass" or (expected in ("fail", "unusable") and got != expected)]
    slow = [(name, seconds) for name, *_, seconds in results if seconds > TIME_LIMIT_S]
    assert not wrong, wrong
    assert not slow, slow


def test_the_real_plans_pass(plans, tmp_path):
    for document in plans:
        assert outcome(document, tmp_path)[:2] == ("pass", "")


@pytest.mark.slow
@pytest.mark.parametrize("which, tampers, at_least", [(0, kinematic_tampers, 80), (1, dynamic_tampers, 25)],
                         ids=["kinematic", "dynamic"])
def test_a_tamper_corpus_is_rejected(plans, tmp_path, which, tampers, at_least):
    cases = tampers(plans[which])
    results = run_corpus(plans[which], cases, tmp_path)
    print(f"{len(results)} tampered plans: " + ", ".join(f"{n} {g}" for g, n in Counter(r[2] for r in results).items()))
    assert len(results) >= at_least
    assert_rejected(results)


@pytest.mark.parametrize("content", [b"\xff\xfe binary", b"[" * 100_000, b'{"version": 1, "robot": NaN}',
                                     b'{"version": 1e999}', b"", b"null", b'{"version": 1, "robot": 1' + b"0" * 5000 + b"}"])
def test_malformed_files_are_refused_with_a_reason(content, tmp_path):
    got, reason, seconds = outcome(content, tmp_path)
    assert got == "unusable" and "plan.json" in reason and seconds < TIME_LIMIT_S


def test_check_exit_codes(plans, tmp_path, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plans[0]))
    assert main(["check", str(path)]) == 0
    broken = copy.deepcopy(plans[0])
    delete_piece("LF", 1)(broken) if len(frames(broken)["LF"]) > 1 else shift_piece("LF", 0, (0.1, 0, 0))(broken)
    path.write_text(json.dumps(broken))
    assert main(["check", str(path)]) == 1
    path.write_bytes(b"\x00\x01")
    assert main(["check", str(path)]) == 2
    assert "plan.json: <file>:" in capsys.readouterr().err
