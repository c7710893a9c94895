"""Re-checking a plan file (`mcplan check`), trusting nothing in it that can be recomputed.

The robot, the environment and the sequence are loaded from the files the plan's sequence names; the
plan's own labels must agree with them. Contact spans, and with them each span's μ (the robot's
DynamicOptions) and the landing intervals the dynamic checks leave out, come from the sequence's
contacts, not from the file: a file whose spans differ fails `contact_spans_match_the_sequence`.
Every curve is checked for gaps, continuity and speed (verify.py), every array for shape and
finiteness (plan_io.py); a malformed document is a SpecError (the command exits 2), a failed check a
failed Report (it exits 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .checks import Check, Report
from .plan_io import dynamic_from_dict, read_plan_document
from .reach import reach_polytopes
from .verify import verify_kinematic

#: How far (s, m, -) a file's contact span may differ from the recomputed one and still match.
SPAN_TOL = 1e-6


@dataclass(frozen=True)
class PlanCheck:
    """The reports of a plan file, by stage ("kinematic", and "dynamic" when the file has one)."""

    reports: tuple[tuple[str, Report], ...]

    @property
    def failed(self) -> int:
        return sum(len(report.failed) for _, report in self.reports)


def check_plan_file(path: str | Path, robot_path=None) -> PlanCheck:
    """Load what the plan's sequence names and re-run every independent check on the plan file."""
    from .inputs import load_plan  # loads the robot model (Pinocchio): keep this module light

    document = read_plan_document(path)
    loaded = load_plan(document, path, robot_path)
    plan, scene, robot = loaded.plan, loaded.inputs.scene, loaded.inputs.robot
    labels = label_check(document, robot.name, scene.name)
    kinematic = verify_kinematic(plan, scene, robot, reach_polytopes(robot))
    reports = [("kinematic", Report((labels,) + kinematic.checks))]
    if "dynamic" in document:
        reports.append(("dynamic", check_dynamic(document, path, plan, robot, scene)))
    return PlanCheck(tuple(reports))


def label_check(document: dict, robot: str, environment: str) -> Check:
    """The plan's top-level robot and environment must be those its sequence loads."""
    wrong = [f"{key} {document[key]!r} (its sequence loads {want!r})"
             for key, want in (("robot", robot), ("environment", environment)) if document[key] != want]
    return Check("labels_match_the_sequence", not wrong, float(len(wrong)), 0.0, "; ".join(wrong)[:200])


def check_dynamic(document: dict, path, plan, robot, scene) -> Report:
    """verify_dynamic on the file's knots with the contact spans recomputed from the sequence."""
    from .dynamic.extract import contact_spans
    from .dynamic.options import DynamicOptions
    from .verify_dynamic import contact_targets, verify_dynamic

    block = dynamic_from_dict(document, path, robot, plan.duration)
    spans = [span.to_json_dict() for span in contact_spans(plan, DynamicOptions.for_robot(robot))]
    differing = spans_differ(block["contacts"], spans)
    block["contacts"] = spans
    report = verify_dynamic(block, robot, scene, targets=contact_targets(plan))
    match = Check("contact_spans_match_the_sequence", not differing, float(bool(differing)), 0.0, differing[:200])
    return Report((match,) + report.checks)


def spans_differ(given: list[dict], recomputed: list[dict]) -> str:
    """'' when the file's spans are the recomputed ones (frame, surface, times, point, normal, μ),
    else what differs first."""
    if len(given) != len(recomputed):
        return f"{len(given)} contact spans in the file, {len(recomputed)} in the sequence"
    key = lambda span: (span["t0"], span["frame"])  # noqa: E731
    for a, b in zip(sorted(given, key=key), sorted(recomputed, key=key)):
        if a["frame"] != b["frame"] or a["surface"] != b["surface"]:
            return f"span {a['frame']}/{a['surface']} where the sequence has {b['frame']}/{b['surface']}"
        numbers = [("t0", a["t0"], b["t0"]), ("t1", a["t1"], b["t1"]), ("mu", a["mu"], b["mu"])]
        numbers += [(k, np.asarray(a[k]), np.asarray(b[k])) for k in ("point", "normal")]
        for name, x, y in numbers:
            if np.max(np.abs(np.asarray(x, dtype=float) - y)) > SPAN_TOL:
                return f"{b['frame']} span at t0={b['t0']:g} s: {name} {np.round(x, 4).tolist()} in the file, " \
                       f"{np.round(y, 4).tolist()} in the sequence"
    return ""
