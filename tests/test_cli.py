"""The headless command line: `mcplan plan` writes a plan that `mcplan check` accepts, and
`mcplan check` rejects a plan whose curve was pushed into an obstacle."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from workbench.cli import main

SEQUENCE = Path(__file__).resolve().parents[1] / "environments" / "sequences" / "g1_knee_knocker.seq.toml"


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "g1.plan.json"
    assert main(["plan", str(SEQUENCE), "--out", str(out)]) == 0
    return out


def test_plan_prints_the_stage_table_and_check_passes(plan_file, capsys):
    assert main(["check", str(plan_file)]) == 0
    text = capsys.readouterr().out
    assert "PASS" in text and "inside its reach polytope" in text


def test_check_catches_a_curve_pushed_into_the_sill(plan_file, tmp_path, capsys):
    document = json.loads(plan_file.read_text())
    # the left foot's piece in the middle of its step over the sill (segment 2, 3 s to 6 s)
    piece = next(p for p in document["kinematic"]["frames"]["LF"] if p["t0"] <= 4.5 <= p["t1"])
    middle = len(piece["control_points"]) // 2
    piece["control_points"][middle] = [0.355, 0.12, 0.2]  # inside the sill
    broken = tmp_path / "broken.plan.json"
    broken.write_text(json.dumps(document))
    assert main(["check", str(broken)]) == 1
    text = capsys.readouterr().out
    assert "FAIL" in text and "sill" in text


def test_bad_sequence_is_a_clear_error_not_a_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.seq.toml"
    bad.write_text('robot = "g1"\nenvironment = "knee_knocker"\n[[segments]]\nduration = -1.0\n')
    assert main(["plan", str(bad)]) == 2
    error = capsys.readouterr().err
    assert "segments[0].duration" in error and "between 0.1 and 300" in error
