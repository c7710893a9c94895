"""Shared fixtures: the model search path holding Valkyrie and ergoCub, and robots loaded once per session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from planner_core.robot import Robot, load_robot
from planner_core.robot.model_files import ROBOT_PATH_ENV

#: Robots whose model is not shipped with mcplan: the file each needs under the model search path.
EXTERNAL_MODELS = {"valkyrie": "valkyrie/valkyrie_hands.urdf", "ergocub": "ergoCub/ergoCub.urdf"}
ROBOT_NAMES = ("g1", "valkyrie", "ergocub", "talos")


def shared_robot_path() -> Path | None:
    """The first folder of $MCPLAN_ROBOT_PATH, then ../shared/robots next to the repository, that holds
    every external model; None when there is none."""
    entries = [Path(p) for p in os.environ.get(ROBOT_PATH_ENV, "").split(os.pathsep) if p]
    entries.append(Path(__file__).resolve().parents[1].parent / "shared" / "robots")
    for folder in entries:
        if all((folder / model).is_file() for model in EXTERNAL_MODELS.values()):
            return folder
    return None


def missing_models_reason(name: str = "Valkyrie/ergoCub") -> str:
    """Why a test needing the external models cannot run; in CI (CI=true) that is a failure, since
    CI must run those robots."""
    reason = (f"{name}: models not found: set {ROBOT_PATH_ENV} to a folder holding "
              f"{' and '.join(EXTERNAL_MODELS.values())} (e.g. ../shared/robots)")
    if os.environ.get("CI") == "true":
        pytest.fail(reason + " — CI must run these robots")
    return reason


@pytest.fixture(scope="session")
def robot_path() -> Path:
    path = shared_robot_path()
    if path is None:
        pytest.skip(missing_models_reason())
    return path


@pytest.fixture(scope="session")
def robots():
    """`robots(name)` loads a packaged robot once per session; external models skip when absent."""
    loaded: dict[str, Robot] = {}

    def load(name: str) -> Robot:
        if name not in loaded:
            search = None
            if name in EXTERNAL_MODELS:
                search = shared_robot_path()
                if search is None:
                    pytest.skip(missing_models_reason(name))
            loaded[name] = load_robot(name, search)
        return loaded[name]

    return load
