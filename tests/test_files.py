"""File safety: the Workspace rules for names typed in the workbench, file modes kept by saves, and
the tomlkit writer keeping a sequence document's comments and untouched values."""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

import pytest

from planner_core.errors import SpecError
from planner_core.files import atomic_write_text, current_umask
from planner_core.sequence import parse_sequence
from workbench import seqfile
from workbench.files import MAX_OPEN_BYTES, Workspace
from workbench.session import packaged_sequences

KNEE_KNOCKER = packaged_sequences()["g1_knee_knocker"]


@pytest.fixture
def workspace(tmp_path):
    (tmp_path / "work").mkdir()
    (tmp_path / "outside").mkdir()
    return Workspace.at(tmp_path / "work")


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def refusal(call) -> str:
    with pytest.raises(SpecError) as caught:
        call()
    return caught.value.problem


# ----------------------------------------------------------------------------------------------
# Which names may be saved and opened


@pytest.mark.parametrize("name", ["../x.toml", "../outside/x.seq.toml", "/tmp/x.seq.toml", "/etc/mcplan.toml",
                                  "sub/../../x.toml"])
def test_saves_outside_the_work_folder_are_refused(workspace, name):
    assert "outside the work folder" in refusal(lambda: workspace.for_save(name))


@pytest.mark.parametrize("name, problem", [
    ("~/x.seq.toml", "'~' is not expanded"), (".bashrc_like", "only"), ("notes.txt", "only"), (".toml", "only"),
    (".hidden.seq.toml", "hidden"), ("", "no file name"), ("x" * 2000 + ".toml", "not a usable"),
    ("a\x00.toml", "not a usable"), ("nofolder/x.seq.toml", "no folder"),
])
def test_bad_names_are_refused(workspace, name, problem):
    assert problem in refusal(lambda: workspace.for_save(name))


def test_symlinks_do_not_escape(workspace):
    outside = workspace.workdir.parent / "outside"
    (outside / "secret.toml").write_text('api_token = "hunter2"\n')
    (workspace.workdir / "link.seq.toml").symlink_to(outside / "secret.toml")
    (workspace.workdir / "out").symlink_to(outside, target_is_directory=True)
    for name in ("link.seq.toml", "out/secret.toml", "out/new.seq.toml"):
        assert "outside the work folder" in refusal(lambda: workspace.for_save(name))
        assert "outside the work folder" in refusal(lambda: workspace.for_open(name))
    inside = workspace.workdir / "real.seq.toml"
    inside.write_text("robot = 'g1'\n")
    (workspace.workdir / "alias.seq.toml").symlink_to(inside)
    assert workspace.for_save("alias.seq.toml").path == inside        # a link inside writes its target


def test_opening_foreign_files_reads_nothing_and_says_nothing_of_them(workspace):
    outside = workspace.workdir.parent / "outside" / "foreign.toml"
    outside.write_text('api_token = "hunter2"\n')
    for name in (str(outside), "/etc/shadow", "/dev/zero", "../outside/foreign.toml"):
        with pytest.raises(SpecError) as caught:
            workspace.for_open(name, suffixes=(".toml", ""))
        assert "api_token" not in str(caught.value) and "hunter2" not in str(caught.value)
    fifo = workspace.workdir / "pipe.seq.toml"
    os.mkfifo(fifo)
    assert "not a regular file" in refusal(lambda: workspace.for_open("pipe.seq.toml"))
    big = workspace.workdir / "big.seq.toml"
    big.write_bytes(b"#" * (MAX_OPEN_BYTES + 1))
    assert "larger than" in refusal(lambda: workspace.for_open("big.seq.toml"))
    assert "no such file" in refusal(lambda: workspace.for_open("absent.seq.toml"))


def test_packaged_files_open_but_are_never_written_from_outside_the_checkout(workspace):
    assert workspace.for_open(str(KNEE_KNOCKER)) == KNEE_KNOCKER.resolve()
    assert "read-only" in refusal(lambda: workspace.for_save(str(KNEE_KNOCKER)))


def test_packaged_files_inside_the_work_folder_need_confirmation():
    checkout = Workspace.at(KNEE_KNOCKER.resolve().parents[2])       # the work folder is the source tree
    target = checkout.for_save(os.path.relpath(KNEE_KNOCKER, checkout.workdir))
    assert target.packaged and target.exists
    assert not checkout.for_save("mine.seq.toml").packaged


def test_references_outside_are_refused(workspace):
    workspace.check_reference("g1", "s.seq.toml", "robot")        # packaged names need no file
    with pytest.raises(SpecError) as caught:
        workspace.check_reference("/etc/foreign.toml", "s.seq.toml", "environment")
    assert caught.value.field == "environment" and "outside the work folder" in caught.value.problem


def test_suggested_save_name_is_never_a_packaged_file(workspace):
    assert workspace.suggested_name(KNEE_KNOCKER) == "g1_knee_knocker.seq.toml"
    mine = workspace.workdir / "mine.seq.toml"
    assert workspace.suggested_name(mine) == "mine.seq.toml" and workspace.suggested_name(None) == "untitled.seq.toml"


# ----------------------------------------------------------------------------------------------
# File modes


def test_new_files_get_644_and_existing_files_keep_their_mode(tmp_path):
    previous = os.umask(0o022)
    try:
        assert current_umask() == 0o022
        fresh = atomic_write_text(tmp_path / "new.seq.toml", "x = 1\n")
        assert mode(fresh) == 0o644
        kept = tmp_path / "kept.seq.toml"
        kept.write_text("x = 1\n")
        kept.chmod(0o640)
        atomic_write_text(kept, "x = 2\n")
        assert mode(kept) == 0o640 and kept.read_text() == "x = 2\n"
    finally:
        os.umask(previous)


def test_plan_json_is_written_644(tmp_path):
    from workbench.cli import main

    previous = os.umask(0o022)
    try:
        out = tmp_path / "plan.json"
        assert main(["plan", str(KNEE_KNOCKER), "--out", str(out)]) == 0
        assert mode(out) == 0o644
    finally:
        os.umask(previous)


# ----------------------------------------------------------------------------------------------
# The tomlkit writer


def test_unchanged_sequence_saves_byte_for_byte(tmp_path):
    for path in packaged_sequences().values():
        saved = seqfile.save_sequence(parse_sequence(path), tmp_path / path.name, original=path)
        assert saved.read_text() == path.read_text(), path.name


def test_edits_keep_comments_and_untouched_values(tmp_path):
    original = KNEE_KNOCKER.read_text()
    sequence = parse_sequence(KNEE_KNOCKER)
    edited = seqfile.set_target(sequence, 0, "LH", [0.355, 0.33, 0.95])
    edited = seqfile.move_segment(edited, 2, -2)          # "3: right hand ..." first
    edited = seqfile.delete_segment(edited, 4)            # "5: both hands back ..." gone
    edited = seqfile.add_seed(edited, [0.5, 0.0, 0.9], frames=["LH"])
    text = seqfile.save_sequence(edited, tmp_path / "mine.seq.toml", original=KNEE_KNOCKER).read_text()
    assert text.startswith(original.splitlines()[0])      # the file's header comment
    headers = [line for line in text.splitlines() if line.startswith("[[segments]]")]
    assert [h.split("#")[1].split(":")[0].strip() for h in headers] == ["3", "1", "2", "4"]
    assert "LH = [0.355, 0.33, 0.95]" in text and "T = [0.12, 0.0, 0.72]" in text
    assert "both hands back" not in text and "[[seeds]]" in text
    assert seqfile.sequences_equal(parse_sequence(tmp_path / "mine.seq.toml"), edited, tol=1e-12)


def test_name_and_description_survive_and_a_broken_original_is_replaced(tmp_path):
    source = tmp_path / "src.seq.toml"
    source.write_text('name = "mine"\ndescription = "keep me"  # why\n' + KNEE_KNOCKER.read_text().split("\n", 1)[1])
    sequence = parse_sequence(source)
    text = seqfile.save_sequence(seqfile.set_duration(sequence, 1, 2.5), tmp_path / "out.seq.toml", original=source).read_text()
    assert 'description = "keep me"  # why' in text and tomllib.loads(text)["segments"][1]["duration"] == 2.5
    broken = tmp_path / "broken.seq.toml"
    broken.write_text("this is [not toml")
    again = seqfile.save_sequence(sequence, tmp_path / "fresh.seq.toml", original=broken)
    assert seqfile.sequences_equal(parse_sequence(again), sequence)


def test_non_finite_numbers_are_not_written(tmp_path):
    sequence = parse_sequence(KNEE_KNOCKER)
    edited = seqfile.set_target(sequence, 0, "LH", [float("nan"), 0.33, 0.95])
    with pytest.raises(ValueError):
        seqfile.save_sequence(edited, tmp_path / "nan.seq.toml", original=KNEE_KNOCKER)
    assert not (tmp_path / "nan.seq.toml").exists()
