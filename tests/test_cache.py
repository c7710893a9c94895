"""The user cache of derived arrays (planner_core.cache) and the robot hulls kept in it."""

import numpy as np

from planner_core import cache
from planner_core.robot.collision_geometry import cached_hull_vertices, hull_vertices


def test_an_array_is_computed_once_then_read_back(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    calls = []

    def compute():
        calls.append(1)
        return np.arange(6.0).reshape(2, 3)

    first = cache.cached_array("things", cache.content_key("v1", b"abc"), compute)
    again = cache.cached_array("things", cache.content_key("v1", b"abc"), compute)
    assert len(calls) == 1 and np.array_equal(first, again)
    assert list((tmp_path / "mcplan" / "things").iterdir())[0].suffix == ".npy"
    other = cache.cached_array("things", cache.content_key("v2", b"abc"), compute)
    assert len(calls) == 2 and np.array_equal(other, first)


def test_a_damaged_or_unwritable_cache_is_recomputed_not_an_error(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    key = cache.content_key("v1", b"x")
    folder = tmp_path / "mcplan" / "things"
    folder.mkdir(parents=True)
    (folder / f"{key}.npy").write_bytes(b"not an array")
    assert np.array_equal(cache.cached_array("things", key, lambda: np.ones(3)), np.ones(3))
    assert np.array_equal(np.load(folder / f"{key}.npy"), np.ones(3))   # the damaged entry was replaced
    monkeypatch.setattr(cache, "writable", lambda folder: False)
    assert np.array_equal(cache.cached_array("things", "fresh", lambda: np.zeros(2)), np.zeros(2))
    assert not (folder / "fresh.npy").exists()


def test_cached_hulls_are_the_decimated_hulls_of_their_own_points(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    rng = np.random.default_rng(3)
    sphere = rng.normal(size=(3000, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    computed = hull_vertices(sphere)
    assert np.array_equal(cached_hull_vertices(sphere), computed)
    assert np.array_equal(cached_hull_vertices(sphere), computed)   # now read from the cache
    moved = sphere + [0.0, 0.0, 1e-3]
    assert not np.array_equal(cached_hull_vertices(moved), computed)   # other points, other entry
    assert len(list((tmp_path / "mcplan" / "hulls").iterdir())) == 2
