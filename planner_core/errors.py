"""The one exception tree of mcplan.

    PlannerError
    ├── SpecError        bad input (file or value); names the file, the field and the problem
    ├── InfeasibleError  a convex stage has no solution; names the stage and the violated families
    └── SolverError      a solver crashed or returned an unusable status
"""

from __future__ import annotations

import re
from dataclasses import dataclass


class PlannerError(Exception):
    """Base class of every error mcplan raises on purpose."""


#: A field path's leading list entry ("segments[1]…", "seeds[0]…"), named 1-based in messages.
NUMBERED_FIELD = re.compile(r"(segments|seeds)\[(\d+)\]")


def field_label(field: str) -> str:
    """How messages name a field: 1-based like the GUI, the file's own path in parentheses
    ("segments[1].motion.LH" → "segment 2 (segments[1].motion.LH)"); other fields as they are."""
    found = NUMBERED_FIELD.match(field)
    if found is None:
        return field
    return f"{found.group(1)[:-1]} {int(found.group(2)) + 1} ({field})"


class SpecError(PlannerError):
    """Bad input: `where` is the file (or object) and `field` the dotted field path at fault."""

    def __init__(self, where: str, field: str, problem: str):
        self.where = str(where)
        self.field = field
        self.problem = problem
        super().__init__(f"{self.where}: {field_label(field)}: {problem}")


@dataclass(frozen=True)
class Violation:
    """One non-zero slack of an elastic re-solve: who broke which constraint family, by how much (m).
    `segment` is the 0-based index into the sequence's segments; messages name it 1-based, as the GUI."""

    segment: int | None
    frame: str | None
    family: str
    amount: float
    #: where it happens (world m), when one point says it: a passage's narrowest point
    point: tuple[float, float, float] | None = None

    def describe(self) -> str:
        parts = []
        if self.segment is not None:
            parts.append(f"segment {self.segment + 1}")
        if self.frame is not None:
            parts.append(self.frame)
        head = ", ".join(parts)
        text = f"{self.family} by {100.0 * self.amount:.1f} cm"
        return f"{head}: {text}" if head else text


class InfeasibleError(PlannerError):
    """A stage has no solution; `violations` say which constraint families would have to give."""

    def __init__(self, stage: str, violations: tuple[Violation, ...] = (), detail: str = ""):
        self.stage = stage
        self.violations = tuple(violations)
        lines = [v.describe() for v in self.violations]
        body = "; ".join(lines) if lines else (detail or "no explanation found")
        super().__init__(f"{stage} is infeasible: {body}")


class SolverError(PlannerError):
    """A solver crashed or returned a status we cannot use (never silently accepted)."""

    def __init__(self, stage: str, solver: str, status: str):
        self.stage = stage
        self.solver = solver
        self.status = status
        super().__init__(f"{stage}: solver {solver} returned status {status!r}")
