"""DynamicOptions: every field's range is checked, in Python and in a robot profile, and documented."""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path

import pytest

from planner_core.dynamic.options import GROUPS, DynamicOptions, option_rows
from planner_core.errors import SpecError
from planner_core.robot import load_robot
from planner_core.robot.model_files import robots_dir

ROOT = Path(__file__).resolve().parents[1]

#: Values refused, per option (NaN and infinities for every number; the issue's list among them).
BAD = {
    "discretisation.dt": [math.nan, 1e308, 0.0, -0.04, "fast", True],
    "discretisation.knots": [[10, 1], [4.5, 4], "44"],
    "contacts.default_friction": [-0.5, 0.0, math.inf],
    "contacts.friction": [{"ground": -0.1}, {"ground": math.nan}, 0.6],
    "contacts.friction_facets": [5, 2, 4.0],
    "contacts.friction_margin": [1.0, -0.1],
    "contacts.damping": [-1.0, math.inf],
    "collision.margin": [-math.inf, -0.01, math.nan],
    "collision.activation": [0.0, 2.0],
    "collision.rounds": [-1, 1.5],
    "collision.enabled": [1, "yes"],
    "model.armature": [-0.01, math.nan],
    "model.locked_joints": ["neck", [1, 2]],
    "solver.max_iterations": [-1, 0, 3.0],
    "solver.threads": [1_000_000, 0],
    "solver.method": ["ipopt"],
    "solver.initial_guess": ["zero"],
    "solver.time_limit_s": [0.0, math.inf],
    "solver.relative_stop": [-1.0, 1.0],
    "solver.warmup_scale": [0.0, 1.5],
    "solver.regularisation_growth": [1.0, math.nan],
    "solver.plateau_window": [-1],
    "weights.cop": [-1.0, math.nan, math.inf],
}


@pytest.mark.parametrize("name,value", [(n, v) for n, values in BAD.items() for v in values])
def test_a_value_outside_its_range_is_refused_by_name(name, value):
    with pytest.raises(SpecError) as error:
        DynamicOptions().updated({name: value})
    assert error.value.field.startswith(name), error.value


def test_every_numeric_field_has_a_range_and_a_doc_line():
    for group, cls in GROUPS.items():
        for item in fields(cls):
            assert item.metadata.get("doc"), f"{group}.{item.name} has no doc line"
            assert "\n" not in item.metadata["doc"]
    checked = {row[0] for row in option_rows() if row[2]}
    unchecked = {row[0] for row in option_rows() if not row[2]}
    assert unchecked == {"discretisation.knots", "contacts.friction", "model.locked_joints"}   # checked by hand, see BAD
    assert len(checked) > 50


def test_the_defaults_are_inside_their_ranges_and_round_trip():
    options = DynamicOptions()
    assert DynamicOptions.from_dict(json.loads(json.dumps(options.to_dict()))) == options
    changed = options.updated({"collision": {"margin": 0.03}, "discretisation.knots": [5, 6], "weights.cop": 2e6})
    assert changed.collision.margin == 0.03 and changed.discretisation.knots == (5, 6) and changed.weights.cop == 2e6
    assert changed.weights.friction == options.weights.friction                     # the rest keep their values
    assert DynamicOptions.from_dict(json.loads(json.dumps(changed.to_dict()))) == changed


def test_unknown_names_are_refused_with_a_hint():
    with pytest.raises(SpecError, match=r"did you mean discretisation\.dt"):
        DynamicOptions().updated({"dt": 0.07})
    with pytest.raises(SpecError) as error:
        DynamicOptions().updated({"collision.mragin": 0.03})
    assert error.value.field == "collision.mragin" and "margin" in error.value.problem


PROFILE_BAD = [
    ("discretisation.dt = nan", "dynamic_options.discretisation.dt"),
    ("discretisation.dt = 1e308", "dynamic_options.discretisation.dt"),
    ("solver.max_iterations = -1", "dynamic_options.solver.max_iterations"),
    ("solver.threads = 1000000", "dynamic_options.solver.threads"),
    ("contacts.default_friction = -0.5", "dynamic_options.contacts.default_friction"),
    ("collision.margin = -inf", "dynamic_options.collision.margin"),
    ("dt = 0.07", "dynamic_options.dt"),
    ("weights.cop = 1e6", "dynamic_options"),
]


def test_a_bad_profile_option_names_the_file_and_the_field(tmp_path):
    """Each line in a g1 profile's [dynamic_options] (one file loaded for real, the others' tables
    parsed by tomllib onto that robot, as load_robot keeps them)."""
    import tomllib
    from dataclasses import replace

    path = tmp_path / "g1.toml"
    path.write_text((robots_dir() / "g1.toml").read_text() + f"\n[dynamic_options]\n{PROFILE_BAD[0][0]}\n")
    robot = load_robot(path)
    for line, field in PROFILE_BAD:
        table = tomllib.loads(f"[dynamic_options]\n{line}\n")["dynamic_options"]
        with pytest.raises(SpecError) as error:
            DynamicOptions.for_robot(replace(robot, dynamic_options=table))
        assert error.value.field == field and error.value.where == str(path), line
    with pytest.raises(SpecError) as error:
        DynamicOptions.for_robot(robot)
    assert error.value.field == "dynamic_options.discretisation.dt" and str(path) in str(error.value)


def test_the_packaged_profiles_load_their_options(robot_path):
    ergocub = DynamicOptions.for_robot(load_robot("ergocub", search_path=robot_path))
    assert ergocub.collision.margin == 0.03 and ergocub.discretisation.dt == 0.07 and ergocub.weights.velocity == 50
    assert ergocub.solver.method == "fddp"
    valkyrie = DynamicOptions.for_robot(load_robot("valkyrie", search_path=robot_path))
    assert set(valkyrie.model.locked_joints) == {"lowerNeckPitch", "neckYaw", "upperNeckPitch"}
    assert valkyrie.collision.samples == 3 and valkyrie.solver.method == "fddp" and valkyrie.weights.joint_limits == 1e6
    g1 = DynamicOptions.for_robot(load_robot("g1"))
    assert g1.model.locked_joints == () and g1.collision.margin == DynamicOptions().collision.margin


def test_docs_list_every_option_with_its_default_and_range():
    text = (ROOT / "docs" / "formats.md").read_text()
    for name, default, allowed, _ in option_rows():
        assert f"| `{name}` | {default} | {allowed} |" in text, f"docs/formats.md does not list {name} as the code has it"
