"""Feasibility envelopes: plan a sequence over a design of scene, robot, sequence and dynamic
parameters, on Ray (docs/formats.md: `*.sweep.toml`).

    spec = load_sweep("environments/sweeps/g1_knee_knocker.sweep.toml")
    run = run_sweep(spec, "out/", workers=2)     # rows in out/results.parquet, plans in out/plans/
    write_report("out/")                         # out/feasibility.png and out/results.html

spec.py the sweep file · paths.py dotted paths into tables and dataclasses · points.py the design
and each point's input files · stages.py what a point runs · worker.py the Ray actor's work ·
results.py the Parquet dataset and resume · runner.py Ray · report.py the map and the table.
"""

from __future__ import annotations

from pathlib import Path

from .spec import SweepSpec, read_sweep
from .stages import STAGES


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file against the stages this version knows."""
    return read_sweep(path, {name: stage.needs for name, stage in STAGES.items()})


__all__ = ["load_sweep", "SweepSpec", "STAGES"]
