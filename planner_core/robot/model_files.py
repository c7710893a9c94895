"""Where robot profiles and model files are found, and loading the model a profile names
(`model = "example-robot-data:NAME"` or `urdf = "DIR/FILE.urdf"` with `package_dirs`)."""

from __future__ import annotations

import difflib
import os
from importlib import resources
from pathlib import Path
from typing import NamedTuple, Sequence

import pinocchio as pin

from ..errors import SpecError
from ..spec import Fields, shown

#: Colon-separated folders searched for the URDF a profile names (after an explicit search_path).
ROBOT_PATH_ENV = "MCPLAN_ROBOT_PATH"
ERD_PREFIX = "example-robot-data:"

SearchPath = str | Path | Sequence[str | Path] | None


class LoadedModel(NamedTuple):
    """A profile's model as loaded: kinematics, collision and visual geometry, and the files read."""

    model: pin.Model
    collision: pin.GeometryModel
    visual: pin.GeometryModel
    files: tuple[Path, ...]


def robots_dir() -> Path:
    """The folder of the packaged robot profiles."""
    return Path(str(resources.files("robots")))


def resolve_profile(name_or_path: str | Path) -> Path:
    """A packaged robot name (`g1`) or a path to a profile TOML file."""
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text or os.sep in text:
        return Path(text)
    path = robots_dir() / f"{text}.toml"
    if len(text) > 100 or not path.is_file():
        known = sorted(p.stem for p in robots_dir().glob("*.toml"))
        raise SpecError(shown(text), "robot", f"no packaged robot of that name (known: {', '.join(known)})")
    return path


def model_search_path(search_path: SearchPath = None) -> list[Path]:
    """Folders searched for URDF files: `search_path` (os.pathsep-separated or a list), then $MCPLAN_ROBOT_PATH."""
    entries: list[str] = []
    if isinstance(search_path, (str, Path)):
        entries += str(search_path).split(os.pathsep)
    elif search_path is not None:
        entries += [str(item) for item in search_path]
    entries += os.environ.get(ROBOT_PATH_ENV, "").split(os.pathsep)
    return [Path(os.path.expanduser(entry)) for entry in entries if entry]


def load_model(root: Fields, path: Path, search_path: SearchPath) -> LoadedModel:
    """The model named by `model = "example-robot-data:NAME"` or `urdf = "..."` (exactly one)."""
    if root.has("model") == root.has("urdf"):
        raise root.error("model", "give exactly one of `model` (example-robot-data:NAME) or `urdf` (a path)")
    if root.has("model"):
        if root.has("package_dirs"):
            raise root.error("package_dirs", "only used with `urdf`")
        return _load_example_robot_data(root)
    urdf = _find_urdf(root, path, search_path)
    package_dirs = [urdf.parent / item for item in root.string_list("package_dirs", [])] or [urdf.parent]
    try:
        model, collision, visual = pin.buildModelsFromUrdf(
            str(urdf), package_dirs=[str(p) for p in package_dirs], root_joint=pin.JointModelFreeFlyer()
        )
    except (RuntimeError, ValueError) as error:
        raise root.error("urdf", f"Pinocchio cannot load {urdf}: {error}") from None
    return LoadedModel(model, collision, visual, (urdf,))


def _load_example_robot_data(root: Fields) -> LoadedModel:
    import example_robot_data

    spec = root.string("model")
    if not spec.startswith(ERD_PREFIX):
        raise root.error("model", f"expected {ERD_PREFIX}NAME, got {spec!r}")
    name = spec[len(ERD_PREFIX):]
    known = sorted(example_robot_data.robots_loader.ROBOTS)
    if name not in known:
        close = difflib.get_close_matches(name, known, n=5)
        raise root.error("model", f"example-robot-data has no robot {name!r} (closest: {', '.join(close) or 'none'})")
    wrapper, _, urdf, srdf = example_robot_data.load_full(name)
    files = tuple(Path(p).resolve() for p in (urdf, srdf) if p)
    return LoadedModel(wrapper.model, wrapper.collision_model, wrapper.visual_model, files)


def _find_urdf(root: Fields, path: Path, search_path: SearchPath) -> Path:
    """The profile's `urdf`: absolute, or relative to the model search path, then the profile's folder."""
    text = os.path.expandvars(os.path.expanduser(root.string("urdf")))
    candidate = Path(text)
    if candidate.is_absolute():
        if candidate.is_file():
            return candidate
        raise root.error("urdf", f"model file not found: {candidate}")
    folders = model_search_path(search_path)
    for folder in [*folders, path.parent]:
        if (folder / candidate).is_file():
            return (folder / candidate).resolve()
    searched = ", ".join(str(f) for f in folders) or "empty"
    raise root.error(
        "urdf",
        f"model file {text!r} not found in the model search path ({searched}). This robot's model is not "
        f"shipped with mcplan: put {text} (with its meshes) under a folder, e.g. DIR/{text}, and pass "
        f"--robot-path DIR or set {ROBOT_PATH_ENV}=DIR (folders separated by '{os.pathsep}')",
    )
