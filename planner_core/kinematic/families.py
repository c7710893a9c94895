"""Constraint families shared by the kinematic OCPs, their strict and elastic forms, and the
explanation of an infeasible problem.

Every inequality block is tagged with its family ("region", "reach", "rigid link", "approach"),
its frame and, per row, the segment the row belongs to. The strict problem imposes the blocks as
they are. The elastic problem adds one non-negative slack (m) per (family, frame, segment) and
minimises their sum: the slacks that stay non-zero name exactly what would have to give, and by
how much — e.g. "segment 2, LH: outside its reach polytope by 4.1 cm".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ..errors import InfeasibleError, Violation
from .solvers import SolveStatus, solve_problem

#: What each family's slack means, for messages.
FAMILY_TEXT = {
    "region": "outside its collision-free region",
    "reach": "outside its reach polytope",
    "rigid link": "knee–foot distance beyond the link length",
    "approach": "not approaching its contact along the surface normal",
}
#: Slacks below this (m) are solver noise, not violations.
SLACK_TOLERANCE = 1e-4


@dataclass
class Block:
    """`lhs <= rhs` row-wise (kind "linear": lhs (r×k), rhs broadcastable) or
    `norm(lhs, axis=1) <= rhs` (kind "norm": lhs (r×3), rhs scalar); `segments[i]` of row i."""

    family: str
    frame: str
    kind: str
    lhs: cp.Expression
    rhs: object
    segments: np.ndarray


@dataclass
class Families:
    blocks: list[Block] = field(default_factory=list)

    def add(self, family: str, frame: str, kind: str, lhs, rhs, segments) -> None:
        segments = np.asarray(segments, dtype=int)
        if len(segments):
            self.blocks.append(Block(family, frame, kind, lhs, rhs, segments))

    def strict(self) -> list[cp.Constraint]:
        constraints = []
        for block in self.blocks:
            if block.kind == "linear":
                constraints.append(block.lhs <= block.rhs)
            else:
                constraints.append(cp.norm(block.lhs, 2, axis=1) <= block.rhs)
        return constraints

    def elastic(self, segment_count: int) -> tuple[list[cp.Constraint], list[tuple[Block, cp.Variable]]]:
        """Constraints with one slack per (block, segment); returns them and the slacks."""
        constraints, slacks = [], []
        for block in self.blocks:
            slack = cp.Variable(segment_count, nonneg=True)
            rows = len(block.segments)
            select = sp.csr_matrix((np.ones(rows), (np.arange(rows), block.segments)), shape=(rows, segment_count))
            relax = select @ slack
            if block.kind == "linear":
                constraints.append(block.lhs <= block.rhs + cp.reshape(relax, (rows, 1), order="C"))
            else:
                constraints.append(cp.norm(block.lhs, 2, axis=1) <= block.rhs + relax)
            slacks.append((block, slack))
        return constraints, slacks


def explain_infeasibility(
    stage: str, families: Families, hard: list[cp.Constraint], segment_count: int, limit: int = 5
) -> InfeasibleError:
    """Solve the elastic problem (`hard` constraints kept, every family relaxed) and turn its
    non-zero slacks into an InfeasibleError."""
    constraints, slacks = families.elastic(segment_count)
    total = cp.sum([cp.sum(slack) for _, slack in slacks])
    problem = cp.Problem(cp.Minimize(total), constraints + hard)
    if solve_problem(problem, f"{stage} (elastic)").status is SolveStatus.INFEASIBLE:
        return InfeasibleError(stage, detail="even with every region, reach, link and approach constraint relaxed "
                               "(the fixed targets or continuity conditions contradict each other)")
    found = []
    for block, slack in slacks:
        for segment, amount in enumerate(np.asarray(slack.value).reshape(-1)):
            if amount > SLACK_TOLERANCE:
                found.append(Violation(segment=segment, frame=block.frame, family=FAMILY_TEXT[block.family], amount=float(amount)))
    found.sort(key=lambda v: -v.amount)
    return InfeasibleError(stage, tuple(found[:limit]))
