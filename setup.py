"""Builds the compiled pieces of mcplan: the inverse kinematics (planner_core/_ik.cpp), and for the
dynamic stage the coal-distance residual (planner_core/dynamic/_distance.cpp), the stacked
frame-position residual (planner_core/dynamic/_frames.cpp), the stacked residual costs
(planner_core/dynamic/_stack.cpp, compiled for the building CPU) and the FDDP solvers whose backward
pass and line search are compiled for it (planner_core/dynamic/_riccati.cpp), against the headers and
libraries that the pip packages of Pinocchio, Crocoddyl and coal install under
site-packages/cmeel.prefix (Eigen comes from cmeel-eigen). Everything else is declared in
pyproject.toml."""

import os
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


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



def host_vector_flags() -> list[str]:
    """AVX2 and FMA when this machine's CPU has both (the extension is built where it runs: pip
    install builds it); Eigen's alignment stays at the 16 bytes of the SSE2-built libraries that the
    code shares objects with, and the code's own Eigen kernels stay private to it (see _riccati.cpp)."""
    try:
        flags = set(Path("/proc/cpuinfo").read_text().split())
    except OSError:
        flags = set()
    if not {"avx2", "fma"} <= flags:
        return []
    # Eigen's heap blocks are plain malloc's, as in those libraries (its default with AVX is its own
    # 32-byte aligned blocks, which free() elsewhere cannot release). Its products' packing buffers,
    # read with aligned AVX loads, must then stay on the stack (32-byte aligned by Eigen): up to 1 MiB
    # (ndx up to ~360), and never Eigen's multi-threaded products (their buffers are on the heap).
    return ["-mavx2", "-mfma", "-DEIGEN_MAX_ALIGN_BYTES=16", "-DEIGEN_MALLOC_ALREADY_ALIGNED=1",
            "-DEIGEN_STACK_ALLOCATION_LIMIT=1048576", "-DEIGEN_DONT_PARALLELIZE", "-fvisibility=hidden",
            "-fvisibility-inlines-hidden"]


def extension(source: str, libraries: list[str], extra: list[str] = ()) -> Extension:
    """The module built from `source` (a .cpp path in the project)."""
    return Extension(
        source.removesuffix(".cpp").replace("/", "."),
        sources=[source],
        depends=["planner_core/dynamic/_residual.hpp"],
        # Crocoddyl 3.2.1 includes Pinocchio headers by their pre-4.0 paths, which Pinocchio 4 keeps in deprecated/
        include_dirs=[str(include), str(include / "pinocchio" / "deprecated"), str(include / "eigen3")],
        library_dirs=[str(prefix / "lib")],
        libraries=libraries + [f"boost_python{python_tag}"],
        define_macros=[("NDEBUG", None)],
        extra_compile_args=["-std=c++17", "-O2", "-Wno-deprecated-declarations", *extra],
        language="c++",
    )


class ParallelBuildExt(build_ext):
    """Compiles the extensions side by side, one per core (each takes about a minute: the Pinocchio
    and Crocoddyl headers), unless -j/--parallel says otherwise."""

    def finalize_options(self):
        super().finalize_options()
        if not self.parallel:
            self.parallel = os.cpu_count() or 1


setup(
    cmdclass={"build_ext": ParallelBuildExt},
    ext_modules=[
        extension("planner_core/_ik.cpp", ["pinocchio_default"]),
        extension("planner_core/dynamic/_distance.cpp", ["crocoddyl", "pinocchio_default", "coal"]),
        extension("planner_core/dynamic/_frames.cpp", ["crocoddyl", "pinocchio_default"]),
        extension("planner_core/dynamic/_stack.cpp", ["crocoddyl", "pinocchio_default"], host_vector_flags()),
        # OpenMP (GCC's libgomp, as Crocoddyl's) for the line search's two rollouts side by side
        extension("planner_core/dynamic/_riccati.cpp", ["crocoddyl", "pinocchio_default", "gomp"],
                  ["-fopenmp", *host_vector_flags()]),
    ],
)
