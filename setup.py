"""Builds the one compiled piece of mcplan: the coal-distance residual of the dynamic stage
(planner_core/dynamic/_distance.cpp), against the headers and libraries that the pip packages of
Pinocchio, Crocoddyl and coal install under site-packages/cmeel.prefix (Eigen comes from cmeel-eigen).
Everything else is declared in pyproject.toml."""

import sys
from pathlib import Path

from setuptools import Extension, setup


def cmeel_prefix() -> Path:
    """The cmeel.prefix folder of the environment building the extension."""
    for entry in sys.path:
        prefix = Path(entry) / "cmeel.prefix"
        if (prefix / "include" / "crocoddyl").is_dir():
            return prefix
    raise RuntimeError("cmeel.prefix with Crocoddyl's headers not found on sys.path: is crocoddyl a build requirement?")


prefix = cmeel_prefix()
include = prefix / "include"
python_tag = f"{sys.version_info.major}{sys.version_info.minor}"

distance = Extension(
    "planner_core.dynamic._distance",
    sources=["planner_core/dynamic/_distance.cpp"],
    # Crocoddyl 3.2.1 includes Pinocchio headers by their pre-4.0 paths, which Pinocchio 4 keeps in deprecated/
    include_dirs=[str(include), str(include / "pinocchio" / "deprecated"), str(include / "eigen3")],
    library_dirs=[str(prefix / "lib")],
    libraries=["crocoddyl", "pinocchio_default", "coal", f"boost_python{python_tag}"],
    define_macros=[("NDEBUG", None)],
    extra_compile_args=["-std=c++17", "-O2", "-Wno-deprecated-declarations"],
    language="c++",
)

setup(ext_modules=[distance])
