"""planner_core.inputs: the one loader of a sequence's scene and robot (CLI, workbench session and job)."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner_core.errors import SpecError
from planner_core.inputs import load_inputs, read_inputs
from planner_core.sequence import parse_sequence

SEQUENCES = Path(__file__).resolve().parents[1] / "environments" / "sequences"


def edited_copy(tmp_path: Path, old: str, new: str) -> Path:
    text = (SEQUENCES / "g1_knee_knocker.seq.toml").read_text()
    assert text.count(old) == 1, old
    path = tmp_path / "edited.seq.toml"
    path.write_text(text.replace(old, new))
    return path


def test_an_unknown_robot_is_an_error_at_the_sequence_robot_field(tmp_path):
    path = edited_copy(tmp_path, 'robot = "g1"', 'robot = "g2"')
    with pytest.raises(SpecError, match="no packaged robot") as info:
        read_inputs(path)
    assert (info.value.where, info.value.field) == (str(path), "robot")


def test_a_missing_environment_file_names_the_sequence_field_and_the_file(tmp_path):
    path = edited_copy(tmp_path, 'environment = "knee_knocker"', 'environment = "rooms/absent.toml"')
    with pytest.raises(SpecError, match="file not found") as info:
        read_inputs(path)
    assert (info.value.where, info.value.field) == (str(path), "environment")
    assert str(tmp_path / "rooms" / "absent.toml") in info.value.problem


def test_inputs_named_again_are_reused_and_a_new_robot_is_loaded():
    first = read_inputs(SEQUENCES / "g1_knee_knocker.seq.toml")
    again = load_inputs(parse_sequence(SEQUENCES / "g1_knee_knocker.seq.toml"), reuse=first)
    assert again.scene is first.scene and again.robot is first.robot
    talos = load_inputs(parse_sequence(SEQUENCES / "talos_knee_knocker.seq.toml"), reuse=first)
    assert talos.scene is first.scene and talos.robot.name == "talos"
