"""`mcplan sweep`: rows equal single runs, resume after a killed worker, bad paths refused early.

One local Ray session (2 CPUs) serves the whole module: starting Ray costs seconds.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from planner_core.errors import InfeasibleError, SpecError
from planner_core.kinematic import plan_kinematic
from planner_core.plan_io import read_plan_document
from planner_core.reach import reach_polytopes
from planner_core.robot import load_robot
from planner_core.scene import load_scene
from planner_core.sequence import load_sequence
from planner_core.sweep import load_sweep
from planner_core.sweep.results import RESULTS, comparable_rows, read_results
from planner_core.sweep.runner import ray_session, run_sweep
from planner_core.sweep.stages import obstacle_margin
from planner_core.verify import verify_kinematic

SIX = Path(__file__).parent / "sweeps" / "g1_six.sweep.toml"
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ray_cluster():
    with ray_session(None, 2) as ray:
        yield ray


def test_workers_import_this_checkout(ray_cluster):
    """Ray's worker processes import the planner_core of this tree, not another installed copy, and
    get one OpenMP thread (hence one OpenBLAS thread) per CPU they hold."""
    def where():
        import planner_core

        return planner_core.__file__, os.environ.get("OMP_NUM_THREADS")

    found, threads = ray_cluster.get(ray_cluster.remote(num_cpus=1)(where).remote())
    assert Path(found).resolve().is_relative_to(REPO), found
    assert threads == "1"


@pytest.fixture(scope="module")
def six(ray_cluster, tmp_path_factory):
    """The six-point sweep run once on 2 workers: (spec, results folder, rows, comparable rows)."""
    spec = load_sweep(SIX)
    out = tmp_path_factory.mktemp("six")
    run = run_sweep(spec, out, workers=2, progress=False)
    assert (run.points, run.ran, run.workers, run.threads) == (6, 6, 2, 1)
    return spec, out, read_results(out).to_pylist(), comparable_rows(out, spec)


def test_rows_equal_points_planned_one_by_one(six):
    """Each point re-planned here alone, from its own files with the ordinary loaders (what
    `mcplan plan points/<id>/sequence.seq.toml` does), gives the sweep's status and figures, and the
    plan file holds the same curves."""
    spec, out, rows, _ = six
    assert [row["point"] for row in rows] == [f"p{i:05d}" for i in range(6)]
    robot = load_robot("g1")
    reach = reach_polytopes(robot)
    statuses = []
    for row in rows:
        folder = out / "points" / row["point"]
        scene = load_scene(folder / "environment.toml")
        assert scene.obstacles[0].vertices[:, 2].max() == pytest.approx(row["sill_height"], abs=1e-12)
        try:
            sequence = load_sequence(folder / "sequence.seq.toml", scene, robot)
        except SpecError as error:
            assert (row["kinematic.status"], row["kinematic.detail"], row["plan"]) == ("invalid", str(error), "")
            statuses.append("invalid")
            continue
        try:
            plan = plan_kinematic(scene, robot, sequence)
        except InfeasibleError as error:
            assert (row["kinematic.status"], row["kinematic.detail"], row["plan"]) == ("infeasible", str(error), "")
            statuses.append("infeasible")
            continue
        report = verify_kinematic(plan, scene, robot, reach)
        assert row["kinematic.status"] == ("feasible" if report.passed else "check_failed")
        assert row["kinematic.regions"] == len(plan.regions)
        assert row["kinematic.min_margin_m"] == obstacle_margin(plan, scene, robot)[0]
        document = read_plan_document(out / row["plan"])
        for frame, trajectory in plan.trajectories.items():
            stored = document["kinematic"]["frames"][frame]
            assert len(stored) == len(trajectory.pieces)
            for piece, saved in zip(trajectory.pieces, stored):
                np.testing.assert_array_equal(piece.control_points, np.array(saved["control_points"]))
        statuses.append(row["kinematic.status"])
    assert statuses == ["feasible", "infeasible", "feasible", "infeasible", "invalid", "invalid"]
    assert rows[1]["kinematic.reason"] == "LK: outside its reach polytope"
    assert rows[4]["kinematic.reason"] == "T target is inside obstacle 'sill' (inflated by 0.150 m)"


def test_killed_worker_loses_nothing_and_resume_adds_no_duplicates(six, tmp_path):
    """kill -9 a worker process mid-sweep: the sweep replaces it and re-runs its point; the rows equal
    the undisturbed run's. Then rows removed as if the sweep had died: the re-run plans exactly those."""
    spec, _, _, reference = six
    out = tmp_path / "killed"
    finished = {}
    thread = threading.Thread(target=lambda: finished.update(run=run_sweep(spec, out, workers=2, progress=False)))
    thread.start()
    deadline = time.monotonic() + 120
    rows = []
    while not rows and time.monotonic() < deadline:
        time.sleep(0.05)
        if (out / RESULTS).is_dir() and any((out / RESULTS).glob("part-*.parquet")):
            rows = read_results(out).to_pylist()
    assert rows, "no row within 2 minutes"
    victim = int(rows[0]["worker"].split(":")[1])
    os.kill(victim, signal.SIGKILL)
    thread.join(timeout=180)
    assert not thread.is_alive()
    after = read_results(out).to_pylist()
    assert comparable_rows(out, spec) == reference
    assert len(rows) < 6, "the sweep had finished before the kill"
    assert all(row["worker"] != rows[0]["worker"] for row in after if row["point"] not in {r["point"] for r in rows})

    parts = sorted((out / RESULTS).glob("part-*.parquet"))
    removed = parts[-2:]
    lost = sum(len(read_results_part(p)) for p in removed)
    for part in removed:
        part.unlink()
    run = run_sweep(spec, out, workers=2, progress=False)
    assert (run.resumed, run.ran) == (6 - lost, lost)
    assert comparable_rows(out, spec) == reference
    assert run_sweep(spec, out, workers=2, progress=False).ran == 0


def read_results_part(path: Path) -> list:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def write_sweep(tmp_path: Path, parameters: str, stages: str = '["kinematic"]') -> Path:
    path = tmp_path / "bad.sweep.toml"
    base = REPO / "environments" / "sequences" / "g1_knee_knocker.seq.toml"
    path.write_text(f'base = "{base}"\nstages = {stages}\n{parameters}')
    return path


@pytest.mark.parametrize("parameter, field, words", [
    ('name = "h"\nvalues = [0.3]\npath = "environment.obstacles.door.size[2]"', "parameters[0].path", "no item named 'door'"),
    ('name = "h"\nvalues = [0.3]\npath = "environment.obstacles.sill.size[3]"', "parameters[0].path", "index out of range"),
    ('name = "h"\nvalues = [0.3]\npath = "scene.sill"', "parameters[0].path", "must start with one of"),
    ('name = "mu"\nvalues = [0.5]\npath = "dynamic.contacts.default_fricton"', "parameters[0].path",
     "no field 'default_fricton'"),
    ('name = "mu"\nvalues = [0.5]\npath = "dynamic.default_friction"', "parameters[0].path",
     "it is contacts.default_friction"),
    ('name = "mu"\nvalues = ["high"]\npath = "dynamic.contacts.default_friction"', "parameters[0].values", "holds a number"),
    ('name = "mu"\nvalues = [-0.5]\npath = "dynamic.contacts.default_friction"', "parameters[0].values", "must be in (0, 2]"),
    ('name = "d"\nvalues = ["long"]\npath = "sequence.segments[1].duration"', "parameters[0].values", "holds a number"),
    ('name = "t"\nvalues = [0]\npath = "dynamic.solver.threads"', "parameters[0].values", "must be in [1, 256]"),
    ('name = "d"\nvalues = { low = 1.0, high = 2.0 }\npath = "sequence.segments[1].duration"', "parameters[0].values",
     "only in a random design"),
])
def test_bad_parameter_is_a_spec_error_naming_the_field(tmp_path, parameter, field, words):
    path = write_sweep(tmp_path, f"[[parameters]]\n{parameter}\n")
    with pytest.raises(SpecError) as caught:
        load_sweep(path)
    assert (caught.value.where, caught.value.field) == (str(path), field)
    assert words in caught.value.problem


def test_bad_value_is_refused_before_anything_runs(tmp_path):
    """A value the loaders refuse (a negative sill height) stops the sweep before Ray starts or a row
    is written, naming the point and the environment's field. The first point is the base scene (its
    sill 0.4 m high: another height, without moving the sill_top surface, is refused too)."""
    path = write_sweep(tmp_path, '[[parameters]]\nname = "h"\nvalues = [0.4, -0.1]\npath = "environment.obstacles.sill.size[2]"\n')
    spec = load_sweep(path)
    out = tmp_path / "out"
    with pytest.raises(SpecError) as caught:
        run_sweep(spec, out, workers=1, progress=False)
    assert caught.value.field == "point p00001 (h = -0.1)"
    assert "obstacles[0].size: every extent must be positive" in caught.value.problem
    assert not out.exists()


def test_unknown_stage_and_foreign_results_folder(tmp_path, six):
    with pytest.raises(SpecError, match="unknown stage 'simulate'"):
        load_sweep(write_sweep(tmp_path, '[[parameters]]\nvalues = [3.0]\npath = "sequence.segments[1].duration"\n',
                               '["kinematic", "simulate"]'))
    with pytest.raises(SpecError, match="needs 'kinematic' before it"):
        load_sweep(write_sweep(tmp_path, '[[parameters]]\nvalues = [3.0]\npath = "sequence.segments[1].duration"\n',
                               '["dynamic"]'))
    other = load_sweep(write_sweep(tmp_path, '[[parameters]]\nvalues = [3.0]\npath = "sequence.segments[1].duration"\n'))
    with pytest.raises(SpecError, match="holds the results of another sweep"):
        run_sweep(other, six[1], workers=1, progress=False)


@pytest.mark.slow
def test_command_killed_mid_sweep_resumes_without_duplicates(six, tmp_path):
    """kill -9 the `mcplan sweep` process itself mid-sweep; re-running the same command completes the
    rest. Each command runs in its own process group, ended here afterwards: a process killed with -9
    cannot stop the Ray it started (its idle agents would exit by themselves within a minute)."""
    spec, _, _, reference = six
    out = tmp_path / "command"
    command = [sys.executable, "-m", "workbench.cli", "sweep", str(SIX), "--out", str(out), "--workers", "2", "--no-progress"]
    with command_group(command) as process:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not ((out / RESULTS).is_dir() and any((out / RESULTS).glob("part-*"))):
            time.sleep(0.05)
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
    before = read_results(out).to_pylist()
    assert 0 < len(before) < 6
    with command_group(command) as process:
        output, _ = process.communicate(timeout=900)
    assert process.returncode == 0, output
    assert f"({len(before)} already done, {6 - len(before)} run" in output
    assert comparable_rows(out, spec) == reference
    shutil.rmtree(out)


@contextlib.contextmanager
def command_group(command: list[str]):
    """`command` started in a new process group, which is killed on the way out."""
    process = subprocess.Popen(command, cwd=REPO, start_new_session=True, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_workbench_opens_a_results_folder_and_loads_a_point(six):
    """The Sweep tab lists the folder's points; picking one loads its scene and sequence and
    re-plans it to the curves of its plan file. A folder outside the work folder is refused."""
    viser = pytest.importorskip("viser")
    from workbench.app import build_app
    from workbench.files import Workspace
    from workbench.session import Session

    _, out, rows, _ = six
    session = Session.open(str(REPO / "environments" / "sequences" / "g1_knee_knocker.seq.toml"))
    server = viser.ViserServer(host="127.0.0.1", port=0)
    wb = build_app(server, session, dynamic_target="dynamic_standin:quick_plan", workspace=Workspace.at(out.parent))
    try:
        session.wait_for(0, 60.0)
        panel = wb.sweep_panel
        panel.folder.value = str(REPO)   # outside the work folder: refused, named in the status
        click(panel.open_button)
        assert "outside the work folder" in wb.status_text and list(panel.points.options) == ["(open a results folder)"]
        panel.folder.value = out.name
        click(panel.open_button)
        labels = list(panel.points.options)[1:]
        assert [label.split(" · ")[0] for label in labels] == [row["point"] for row in rows]
        assert labels[2].endswith("· feasible") and labels[1].endswith("· kinematic: LK: outside its reach polytope")
        panel.points.value = labels[2]
        click(panel.points)
        session.wait_for(session.generation, 60.0)
        assert session.result.ok
        assert session.scene.obstacles[0].vertices[:, 2].max() == pytest.approx(rows[2]["sill_height"])
        stored = read_plan_document(out / rows[2]["plan"])["kinematic"]["frames"]["LF"]
        pieces = session.result.plan.trajectories["LF"].pieces
        # the same plan to a nanometre (the sweep's worker and the GUI run BLAS on different thread counts)
        np.testing.assert_allclose(pieces[-1].control_points, np.array(stored[-1]["control_points"]), rtol=0, atol=1e-9)
    finally:
        wb.close()
        server.stop()


def click(handle) -> None:
    """What a browser does to a button or a dropdown: run its update callbacks."""
    for callback in list(handle._impl.update_cb):
        callback(None)
