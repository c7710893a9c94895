"""Reach polytopes: quality on fresh samples, the fit on known shapes, and the cache."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import planner_core.reach as reach
from planner_core.geometry import Polytope
from planner_core.frames import REACH_FRAMES
from planner_core.reach import fit_polytope, reach_polytopes, reach_quality, reach_samples
from planner_core.robot import ReachOptions, load_robot
from planner_core.robot.model_files import robots_dir

from conftest import ROBOT_NAMES

FRESH_SEED = 2024  # independent of the profiles' fitting seed (0)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_reach_polytopes_hold_fresh_samples_tightly(robots, name):
    robot = robots(name)
    polytopes = reach_polytopes(robot)
    fresh = reach_samples(robot, 10_000, FRESH_SEED)
    assert set(polytopes) == set(REACH_FRAMES)
    for frame, polytope in polytopes.items():
        quality = reach_quality(polytope, fresh[frame])
        assert len(polytope.b) <= robot.reach.planes
        assert quality.inside >= 0.99, f"{frame}: {100 * quality.inside:.2f} % inside"
        assert quality.volume_ratio <= 1.5, f"{frame}: {quality.volume_ratio:.2f} x the samples' hull"
        assert quality.max_outside < 0.10, f"{frame}: a sample {100 * quality.max_outside:.1f} cm outside"


def test_fit_recovers_a_box():
    """Reference shape: points filling a box give back that box (6 planes, no margin)."""
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.3, -0.1, 0.2], [0.5, 0.4, 0.3], size=(20_000, 3))
    polytope = fit_polytope(points, planes=6, margin=0.0)
    assert np.all(polytope.contains(points))
    assert np.sort(np.abs(polytope.A).max(axis=1)).min() > np.cos(np.radians(2.0))  # axis-aligned faces
    assert polytope.volume == pytest.approx(0.8 * 0.5 * 0.1, rel=0.02)


def test_fit_copes_with_a_thin_curved_shell():
    """Knee-like samples: a 1 cm thick spherical cap of radius 0.4 m."""
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(10_000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    cap = directions[directions[:, 2] < -0.6]
    points = cap * rng.uniform(0.395, 0.405, size=(len(cap), 1))
    polytope = fit_polytope(points, planes=30)
    assert np.all(polytope.contains(points))
    assert polytope.volume / ConvexHull(points).volume < 1.5


def test_cache_is_rebuilt_when_the_profile_changes(tmp_path, monkeypatch):
    profile = tmp_path / "g1.toml"
    text = (robots_dir() / "g1.toml").read_text().replace("samples = 10000", "samples = 500")
    profile.write_text(text.replace("planes = 30", "planes = 12"))
    builds = []
    original = reach.build_reach
    monkeypatch.setattr(reach, "build_reach", lambda robot, seed=None: builds.append(robot) or original(robot, seed))

    robot = load_robot(profile)
    first = reach_polytopes(robot)
    assert len(builds) == 1 and (tmp_path / "g1.reach.npz").is_file()
    again = reach_polytopes(robot)
    assert len(builds) == 1, "an unchanged profile must reuse the cache"
    assert all(np.allclose(first[f].A, again[f].A, atol=1e-12) and np.allclose(first[f].b, again[f].b, atol=1e-12) for f in first)
    tuned = profile.read_text().replace('model = "example-robot-data:g1"', 'model = "example-robot-data:g1"\ndynamic_locked_joints = ["left_wrist_*"]', 1)
    tuned += "\n[dynamic_weights]\n# tuned\ncop = 2e6\n"
    assert "left_wrist_*" in tuned
    profile.write_text(tuned)   # no reach input
    reach_polytopes(load_robot(profile))
    assert len(builds) == 1, "comments, dynamic weights and dynamic-stage locked joints must not rebuild the cache"

    profile.write_text(profile.read_text().replace("T = 0.15 ", "T = 0.16 "))
    changed = load_robot(profile)
    reach_polytopes(changed)
    assert len(builds) == 2, "a changed profile must rebuild the cache"
    assert reach.load_cached(changed) is not None and reach.load_cached(robot) is None


def test_cache_falls_back_to_the_user_folder(tmp_path, monkeypatch, robots):
    profile = tmp_path / "profiles" / "g1.toml"
    profile.parent.mkdir()
    profile.write_text((robots_dir() / "g1.toml").read_text())
    robot = replace(robots("g1"), profile_path=profile, reach=ReachOptions(samples=300, planes=8))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(reach, "writable", lambda folder: folder != profile.parent)
    polytopes = {f: Polytope.box([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]) for f in REACH_FRAMES}
    path = reach.save_cache(robot, polytopes)
    assert path == tmp_path / "xdg" / "mcplan" / "g1.reach.npz"
    loaded = reach.load_cached(robot)
    assert loaded is not None and np.allclose(loaded["LH"].b, 1.0)
