"""Hostile input files: one regression test per signature of issue 23 (tracebacks, hangs, inputs
accepted but wrong), each a SpecError naming the file and the exact field; the plan-time guard; and
a hypothesis fuzz of the TOML loaders and plan_kinematic (bounded to about a minute)."""

from __future__ import annotations

import functools
import math
import tomllib
from pathlib import Path

import pytest
import tomlkit
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner_core.errors import InfeasibleError, PlannerError, SpecError
from planner_core.inputs import read_inputs
from planner_core.kinematic import plan_kinematic
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence

ROOT = Path(__file__).resolve().parents[1]
ENV = ROOT / "environments/knee_knocker.toml"
SEQ = ROOT / "environments/sequences/g1_knee_knocker.seq.toml"


def toml(table: dict) -> str:
    return tomlkit.dumps(table)


def changed(base: Path, keys, new) -> dict:
    table = tomllib.loads(base.read_text())
    target = table
    for key in keys[:-1]:
        target = target.setdefault(key, {}) if isinstance(target, dict) else target[key]
    if isinstance(target, list) and keys[-1] == len(target):
        target.append(new)
    else:
        target[keys[-1]] = new
    return table


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


@pytest.fixture(scope="module")
def scene():
    return load_scene("knee_knocker")


def refused(load, path: Path, field: str) -> SpecError:
    with pytest.raises(SpecError) as info:
        load(path)
    assert info.value.field == field, str(info.value)
    assert Path(info.value.where) == path, str(info.value)
    assert len(str(info.value)) < 1000   # never an echo of a huge value
    return info.value


# ------------------------------------------------------------------ file-level signatures
@pytest.mark.parametrize("content", [bytes(range(256)), ENV.read_bytes().replace(b"=", b'= "\xe9" #', 1),
                                     ("name = " + "{a = " * 3000 + "1" + "}" * 3000).encode(),
                                     b"#" * (2 << 20), b"x = 1" + b"0" * 5000])
@pytest.mark.parametrize("kind", ["scene", "sequence", "robot"])
def test_unreadable_files_are_spec_errors(tmp_path, content, kind):
    path = tmp_path / ("f.seq.toml" if kind == "sequence" else "f.toml")
    path.write_bytes(content)
    load = {"scene": load_scene, "sequence": read_inputs, "robot": load_robot}[kind]
    refused(load, path, "<file>")


@pytest.mark.parametrize("target", ["/dev/zero", "/tmp/", "/nonexistent/" + "n" * 300, "r" * 100_000])
@pytest.mark.parametrize("key", ["environment", "robot"])
def test_references_to_non_files_name_the_sequence_field(tmp_path, target, key):
    path = tmp_path / "s.seq.toml"
    path.write_text(toml(changed(SEQ, [key], target)))
    refused(read_inputs, path, key)


# ------------------------------------------------------------------ numbers out of range
@pytest.mark.parametrize("duration", [5e-324, 2 ** 63, 1e300, 1e9, 1e-9, 0.0, -1.0, math.nan, math.inf])
def test_absurd_durations_are_refused(tmp_path, duration, scene, g1):
    path = tmp_path / "s.seq.toml"
    path.write_text(toml(changed(SEQ, ["segments", 0, "duration"], duration)))
    refused(lambda p: load_sequence(p, scene, g1), path, "segments[0].duration")


@pytest.mark.parametrize("keys, new, field", [
    (["domain", "upper"], [1e300] * 3, "domain.upper"),
    (["domain", "upper"], [1.6, 0.8, 1e-9], "domain.upper"),
    (["surfaces", 1, "point"], [1e300] * 3, "surfaces[1].point"),
    (["surfaces", 1, "normal"], [1e300, 0.0, 1e300], "surfaces[1].normal"),
    (["surfaces", 4], {"name": "ground", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}, "surfaces[4].name"),
    (["obstacles", 4], {"name": "sheet", "kind": "polytope", "vertices": [[1.0, -0.5, 0.5], [1.2, -0.5, 0.5],
                                                                         [1.0, 0.5, 0.5], [1.2, 0.5, 0.5000001]]},
     "obstacles[4].vertices"),
    (["description"], 3, "description"), (["description"], [1], "description"), (["description"], {"a": 1}, "description"),
    (["obstacles", 0, "size"], [0.11, 1e9, 0.4], "obstacles[0].size"),
    (["seeds"], [{"point": [0.0, 0.0, 1.0]}] * 51, "seeds"),
])
def test_environment_values_accepted_before_are_refused(tmp_path, keys, new, field):
    path = tmp_path / "e.toml"
    path.write_text(toml(changed(ENV, keys, new)))
    refused(load_scene, path, field)


@pytest.mark.parametrize("keys, new", [(["description"], 3), (["description"], [1]), (["name"], {"a": 1}),
                                       (["segments"], [{"duration": 1.0}] * 101)])
def test_sequence_values_accepted_before_are_refused(tmp_path, keys, new, scene, g1):
    path = tmp_path / "s.seq.toml"
    path.write_text(toml(changed(SEQ, keys, new)))
    refused(lambda p: load_sequence(p, scene, g1), path, keys[0])


@pytest.mark.parametrize("owner", ["environment", "sequence"])
def test_a_start_at_the_domain_edge_is_a_spec_error(tmp_path, owner, g1):
    """xy = [0, 0.79] puts a hand outside the domain (it raised "no region of LF holds ...")."""
    environment = tmp_path / "e.toml"
    sequence = tmp_path / "s.seq.toml"
    env_table = changed(ENV, ["start", "xy"], [0.0, 0.79]) if owner == "environment" else tomllib.loads(ENV.read_text())
    environment.write_text(toml(env_table))
    seq_table = changed(SEQ, ["environment"], str(environment))
    if owner == "sequence":
        seq_table["start"] = {"xy": [0.0, 0.79], "yaw": 0.0}
    sequence.write_text(toml(seq_table))
    where = environment if owner == "environment" else sequence
    refused(lambda p: load_sequence(sequence, load_scene(environment), g1), where, "start.xy")


ROBOT = ROOT / "robots/g1.toml"


@pytest.mark.parametrize("keys, new, field", [
    (["description"], 3, "description"), (["description"], {"a": 1}, "description"),
    (["reach", "samples"], 10 ** 9, "reach.samples"), (["reach", "planes"], 2 ** 63, "reach.planes"),
    (["frames", "T"], "root_joint", "frames.T"), (["frames", "T"], "universe", "frames.T"),
    (["frames", "RF"], "left_ankle_pitch_link", "frames.RF"),
])
def test_robot_values_accepted_before_are_refused(tmp_path, keys, new, field):
    path = tmp_path / "r.toml"
    path.write_text(toml(changed(ROBOT, keys, new)))
    refused(load_robot, path, field)


def test_a_huge_robot_name_is_a_spec_error():
    with pytest.raises(SpecError, match="no packaged robot") as info:
        load_robot("r" * 100_000)
    assert info.value.field == "robot" and len(str(info.value)) < 1000


# ------------------------------------------------------------------ the plan-time guard
def test_plan_kinematic_refuses_a_plan_that_fails_a_check(monkeypatch, tmp_path, scene, g1):
    """plan_kinematic returns only plans that verify_kinematic passes: here a check made to fail
    turns the plan into an InfeasibleError that names it."""
    import planner_core.kinematic as kinematic
    from planner_core.checks import Check, Report

    original = kinematic.verify_kinematic

    def stricter(plan, *args):
        report = original(plan, *args)
        assert report.passed   # the real plan passes ...
        return Report(report.checks + (Check.at_most("speed within limit", 3.0, 2.0, "m/s", frame="LH"),))

    monkeypatch.setattr(kinematic, "verify_kinematic", stricter)
    with pytest.raises(InfeasibleError, match=r"speed within limit \(LH\) 3 > 2"):
        plan_kinematic(scene, g1, load_sequence(SEQ, scene, g1))


# ------------------------------------------------------------------ hypothesis fuzz
HOSTILE = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2 ** 70, 2 ** 70),
                    st.text(max_size=30), st.booleans(), st.lists(st.floats(), max_size=5), st.just({}), st.just([]),
                    st.sampled_from(["/dev/zero", "/tmp/", "auto", "ground", "LF"]))


def leaves(table, path=()):
    items = table.items() if isinstance(table, dict) else enumerate(table) if isinstance(table, list) else ()
    for key, child in items:
        yield path + (key,)
        yield from leaves(child, path + (key,))


def mutated(base: Path, data) -> dict:
    table = tomllib.loads(base.read_text())
    for _ in range(data.draw(st.integers(1, 3))):
        paths = list(leaves(table))
        keys = data.draw(st.sampled_from(paths))
        target = table
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = data.draw(HOSTILE)
    return table


FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)


@FUZZ
@given(data=st.data())
def test_fuzz_scene_and_sequence_loaders(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("fuzz")
    environment, sequence = folder / "e.toml", folder / "s.seq.toml"
    environment.write_text(toml(mutated(ENV, data)))
    seq_table = mutated(SEQ, data)
    seq_table["environment"], seq_table["robot"] = str(environment), "g1"
    sequence.write_text(toml(seq_table))
    try:
        load_sequence(sequence, load_scene(environment), fuzz_robot())
    except PlannerError as error:
        assert isinstance(error, SpecError) and error.where in (str(environment), str(sequence)), str(error)


@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(data=st.data())
def test_fuzz_plan_kinematic_targets(tmp_path_factory, data):
    """Targets and durations moved at random: a plan that passes every check, or a PlannerError."""
    from planner_core.reach import reach_polytopes
    from planner_core.verify import verify_kinematic

    table = tomllib.loads(SEQ.read_text())
    for segment in table["segments"]:
        segment["duration"] = data.draw(st.floats(0.1, 6.0))
        for frame, target in segment.get("motion", {}).items():
            if isinstance(target, list):
                segment["motion"][frame] = [x + data.draw(st.floats(-0.3, 0.3)) for x in target]
    path = tmp_path_factory.mktemp("fuzzplan") / "s.seq.toml"
    path.write_text(toml(table))
    scene, robot = load_scene("knee_knocker"), fuzz_robot()
    try:
        plan = plan_kinematic(scene, robot, load_sequence(path, scene, robot))
    except PlannerError:
        return
    assert verify_kinematic(plan, scene, robot, reach_polytopes(robot)).passed


@functools.cache
def fuzz_robot():
    return load_robot("g1")
