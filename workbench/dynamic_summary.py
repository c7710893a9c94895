"""The dynamic result as text a person reads: a compact summary and the full report as a rounded
table (markdown for the Dynamics panel). Pure functions of a DynamicReport; no Python repr ever
reaches the page (mappings become "name value" lists, floats 3 significant digits).

Status words are plain text in a coloured badge (no emoji: a browser without an emoji font shows
those as empty boxes).
"""

from __future__ import annotations

from dataclasses import fields
from enum import Enum
from typing import Mapping

from planner_core.dynamic.result import DynamicReport, FrameTracking

GOOD, BAD, BUSY, STALE = "#1a7f37", "#dc1e1e", "#9a6700", "#6e7781"


def badge(word: str, color: str) -> str:
    """A status word in bold colour, e.g. badge("DONE", GOOD)."""
    return f"<b style='color:{color}'>{word}</b>"


def number(value: float, digits: int = 3) -> str:
    """A float with `digits` significant digits ("0.24", "1.32e+04", "-0.0031")."""
    return f"{float(value):.{digits}g}"


def centimetres(value_m: float) -> str:
    return f"{100.0 * float(value_m):.1f} cm"


def worst_joint(report: DynamicReport) -> str:
    if not report.torque_ratio:
        return ""
    name = max(report.torque_ratio, key=lambda j: report.torque_ratio[j])
    return f" ({name})"


def worst_tracking(report: DynamicReport) -> tuple[str, float]:
    """The frame with the largest tracking RMS (m), or ("", 0)."""
    if not report.tracking:
        return "", 0.0
    frame = max(report.tracking, key=lambda f: report.tracking[f].rms)
    return frame, float(report.tracking[frame].rms)


def summary_markdown(report: DynamicReport, wall_s: float, stale: bool = False) -> str:
    """Status, iterations, time, max τ/limit, min clearance, friction/CoP margins, tracking RMS."""
    if stale:
        head = f"{badge('STALE', STALE)} dynamic job done, but the sequence changed since: re-run dynamics"
    else:
        head = f"{badge('DONE', GOOD if report.converged else BUSY)} dynamic job done"
    frame, rms = worst_tracking(report)
    rows = [
        ("status", f"{report.status}, {report.iterations} iterations"),
        ("time", f"{wall_s:.1f} s (solve {report.solve_seconds:.1f} s)"),
        ("max τ/limit", number(report.max_torque_ratio, 2) + worst_joint(report)),
        ("min clearance", centimetres(report.min_clearance_m) + (f" ({report.min_clearance_pair})" if report.min_clearance_pair else "")),
        ("friction / CoP", f"{number(report.max_friction_violation, 2)} mg / {1e3 * report.max_cop_violation_m:.1f} mm over"),
        ("tracking RMS", f"{centimetres(rms)} ({frame})" if frame else "none"),
    ]
    return f"{head}\n\n" + table(rows)


def table(rows) -> str:
    return "| | |\n|---|---|\n" + "\n".join(f"| {name} | {value} |" for name, value in rows)


def readable(value) -> str:
    """One report field as text: rounded floats, "name value" lists for mappings, no repr."""
    if isinstance(value, Enum):
        return str(value.value)
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return number(value)
    if isinstance(value, FrameTracking):
        return f"RMS {centimetres(value.rms)}, max {centimetres(value.max)} ({value.role})"
    if isinstance(value, Mapping):
        items = sorted(value.items(), key=lambda kv: -kv[1] if isinstance(kv[1], float) else 0.0)
        return "; ".join(f"{key} {readable(item)}" for key, item in items) or "none"
    if isinstance(value, (tuple, list)):
        if value and all(isinstance(e, tuple) and len(e) == 3 for e in value):   # target errors
            return "; ".join(f"segment {j + 1} {f} {centimetres(e)}" for j, f, e in value)
        return ", ".join(readable(e) for e in value) or "none"
    return str(value)


def report_markdown(report: DynamicReport) -> str:
    """Every field of the report, one row each, rounded."""
    return table((f.name.replace("_", " "), readable(getattr(report, f.name))) for f in fields(report))
