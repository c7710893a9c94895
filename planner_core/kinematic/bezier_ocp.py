"""OCP (15): smooth Bézier guides for every frame, minimum weighted squared jerk.

Each frame's trajectory is a chain of Bézier pieces (degree `order`) laid out by the time
distribution. Constraints, all linear or second-order-cone in the control points:
  region      every control point of a piece inside the piece's region (convex hull property),
  reach       the torso-relative curve x_f(t) − x_T(t) inside f's reach polytope for all t,
  rigid link  ||x_F(t) − x_K(t)|| <= l for all t,
  continuity  position, velocity and acceleration across every junction of a frame,
  rest        zero velocity and acceleration at the start and the end of the plan,
  targets     a motion frame's last piece of a segment ends at its target; fixed pieces constant,
  approach    (12)–(13): a frame reaching a contact arrives along −n, the surface normal.

Why the torso-relative constraints stay convex although frames change regions at different times:
x_f and x_T are both piecewise polynomials, but with different breakpoints. On every interval
between consecutive breakpoints of *either* curve, both are single polynomials of the same degree;
restricting a Bézier piece to a sub-interval is a linear map of its control points (de Casteljau
subdivision, `bezier.restriction_matrix`). So on each such interval the difference x_f − x_T is
itself a Bézier curve whose control points are linear in the decision variables, and requiring
those control points to satisfy H_f p <= d_f (resp. ||p|| <= l) keeps the whole difference curve
inside the polytope (resp. ball) by the convex hull property. The difference control points are
auxiliary variables tied by equalities: each polytope row then touches 3 variables instead of 48,
which keeps Clarabel's KKT system sparse. Pairing control points by index across
pieces of different durations — as a naive formulation does — constrains nothing meaningful.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ..bezier import difference_matrix, gram_matrix, restriction_matrix
from ..frames import FOOT_OF, FRAMES
from ..geometry import Polytope
from ..iris import Region
from ..sequence import PlannedSequence
from .families import Families
from .timing import PieceSpec


#: Fraction of the knee–foot link length below which the shorter relaxed link is penalised.
STRETCH_FRACTION = 0.8


@dataclass(frozen=True)
class BezierOptions:
    #: Degree of every Bézier piece. 6 is the lowest that leaves a free control point between rest
    #: conditions (zero velocity and acceleration) at both ends; 7 leaves two, at ~25 % more solve
    #: time. Every shipped sequence plans and verifies with either.
    order: int = 6
    #: Weights α_d of the squared d-th derivative in the cost, d = 1, 2, 3 (jerk by default).
    derivative_weights: tuple[float, float, float] = (0.0, 0.0, 1.0)
    #: Penalty (per metre, per difference control point) on a knee–foot link shorter than
    #: STRETCH_FRACTION of its length along the standing shin direction.
    stretch_weight: float = 10.0


@dataclass
class BezierProblem:
    problem: cp.Problem
    control: dict[str, cp.Variable]
    known: dict[str, cp.Parameter]
    known_rows: dict[str, list[int]]
    known_values: dict[str, list]
    pieces: dict[str, list[PieceSpec]]
    families: Families
    hard: list[cp.Constraint]
    order: int

    def set_known(self, planned: PlannedSequence) -> None:
        for frame, parameter in self.known.items():
            parameter.value = np.array([resolve_known(planned, key) for key in self.known_values[frame]])

    def control_points(self, frame: str, piece: int) -> np.ndarray:
        n1 = self.order + 1
        return np.asarray(self.control[frame].value[piece * n1:(piece + 1) * n1])


def resolve_known(planned: PlannedSequence, key: tuple) -> np.ndarray:
    kind, frame, segment = key
    return np.asarray(planned.start[frame] if kind == "start" else planned.targets[segment][frame])


def breakpoint_restrictions(a: list[PieceSpec], b: list[PieceSpec], order: int, boundaries: np.ndarray):
    """Sparse S_a, S_b mapping stacked control points of two chains to the control points of both
    restricted to each interval between breakpoints of either; and each interval's segment.

    Where both pieces are fixed (constant) one restricted point stands for all of them. Rows are
    labelled with the segment (of `boundaries`, the sequence's times) holding their interval."""
    times = np.unique(np.round([p.t0 for p in a] + [p.t1 for p in a] + [p.t0 for p in b] + [p.t1 for p in b], 12))
    n1 = order + 1
    rows_a, rows_b, segments = [], [], []
    for lo, hi in zip(times[:-1], times[1:]):
        if hi - lo < 1e-9:
            continue
        mid = 0.5 * (lo + hi)
        indices = [next(i for i, p in enumerate(chain) if p.t0 - 1e-12 <= mid <= p.t1 + 1e-12) for chain in (a, b)]
        both_fixed = all(chain[k].role == "fixed" for chain, k in zip((a, b), indices))
        rows = 1 if both_fixed else n1
        for chain, k, out in zip((a, b), indices, (rows_a, rows_b)):
            piece = chain[k]
            R = restriction_matrix(order, (lo - piece.t0) / (piece.t1 - piece.t0), (hi - piece.t0) / (piece.t1 - piece.t0))
            out.append((R[:rows], k * n1))
        segment = int(np.clip(np.searchsorted(boundaries, mid) - 1, 0, len(boundaries) - 2))
        segments.extend([segment] * rows)
    return stack_blocks(rows_a, n1 * len(a)), stack_blocks(rows_b, n1 * len(b)), np.array(segments)


def stack_blocks(blocks: list[tuple[np.ndarray, int]], width: int) -> sp.csr_matrix:
    """Rows of dense blocks placed at column offsets, stacked: one sparse matrix (width columns)."""
    data, rows, cols, top = [], [], [], 0
    for block, column in blocks:
        r, c = np.nonzero(np.ones_like(block, dtype=bool))
        data.append(block[r, c])
        rows.append(r + top)
        cols.append(c + column)
        top += block.shape[0]
    return sp.csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(top, width))


def continuity_matrix(pieces: list[PieceSpec], order: int) -> sp.csr_matrix:
    """Rows: position, velocity and acceleration jumps at each junction of a chain (must be 0)."""
    n1 = order + 1
    rows = []
    for k in range(len(pieces) - 1):
        left, right = pieces[k], pieces[k + 1]
        for derivative in range(3):
            D = difference_matrix(order, derivative)
            row = np.zeros(n1 * len(pieces))
            row[k * n1:(k + 1) * n1] = D[-1] / (left.t1 - left.t0) ** derivative
            row[(k + 1) * n1:(k + 2) * n1] -= D[0] / (right.t1 - right.t0) ** derivative
            rows.append(row)
    return sp.csr_matrix(np.array(rows)) if rows else sp.csr_matrix((0, n1 * len(pieces)))


def jerk_factor(pieces: list[PieceSpec], order: int, weights) -> sp.csr_matrix:
    """L with Σ_pieces Σ_d α_d ∫ ||x^(d)||² dt = ||L Y||_F² (block-diagonal over pieces)."""
    blocks = []
    for piece in pieces:
        duration = piece.t1 - piece.t0
        parts = []
        for d, alpha in enumerate(weights, start=1):
            if alpha > 0 and d <= order:
                G = gram_matrix(order - d)
                chol = np.linalg.cholesky(G)
                parts.append(np.sqrt(alpha) * chol.T @ difference_matrix(order, d) / duration ** (d - 0.5))
        blocks.append(np.vstack(parts))
    return sp.block_diag(blocks, format="csr")


def build_bezier(
    planned: PlannedSequence, pieces: dict[str, list[PieceSpec]], regions: list[Region],
    reach: dict[str, Polytope], link_length: dict[str, float], options: BezierOptions,
) -> BezierProblem:
    order = options.order
    n1 = order + 1
    control = {f: cp.Variable((n1 * len(pieces[f]), 3), name=f"bezier_{f}") for f in FRAMES}
    families = Families()
    hard: list[cp.Constraint] = []
    known: dict[str, cp.Parameter] = {}
    known_rows: dict[str, list[int]] = {}
    known_values: dict[str, list] = {}

    for frame in FRAMES:
        chain, Y = pieces[frame], control[frame]
        by_region: dict[int, list[int]] = {}
        for k, piece in enumerate(chain):
            # a fixed piece's control points are all equal (hard constraint below): test one
            count = 1 if piece.role == "fixed" else n1
            by_region.setdefault(piece.region, []).extend(range(k * n1, k * n1 + count))
        for region, rows in by_region.items():
            families.add("region", frame, "linear", Y[rows] @ regions[region].A.T, regions[region].b[None, :],
                         [chain[r // n1].segment for r in rows])
        if frame != "T":
            S_f, S_T, segments = breakpoint_restrictions(chain, pieces["T"], order, planned.sequence.times)
            relative = cp.Variable((S_f.shape[0], 3), name=f"relative_{frame}")
            hard.append(relative == S_f @ Y - S_T @ control["T"])
            polytope = reach[frame]
            families.add("reach", frame, "linear", relative @ polytope.A.T, polytope.b[None, :], segments)
        C = continuity_matrix(chain, order)
        if C.shape[0]:
            hard.append(C @ Y == 0)
        rows, values = [0], [("start", frame, None)]
        rest = [(0, 1), (0, 2), (len(chain) * n1 - 1, len(chain) * n1 - 2), (len(chain) * n1 - 1, len(chain) * n1 - 3)]
        for a, b in rest:
            hard.append(Y[a] == Y[b])
        approach_rows = []
        for k, piece in enumerate(chain):
            base = k * n1
            if piece.role == "fixed":
                hard.append(Y[base + 1:base + n1] == np.ones((order, 1)) @ Y[base][None, :])
            if piece.role == "motion" and piece.last_in_segment:
                rows.append(base + order)
                values.append(("target", frame, piece.segment))
                normal = planned.approach[piece.segment].get(frame)
                if normal is not None:
                    approach_rows.append((base, piece.segment, np.asarray(normal)))
        for base, segment, normal in approach_rows:
            step = Y[base + order - 2] - Y[base + order - 3]     # last velocity control point left free
            tangential = np.eye(3) - np.outer(normal, normal)
            lhs = cp.hstack([tangential @ step, -(tangential @ step), cp.reshape(normal @ step, (1,), order="C")])
            families.add("approach", frame, "linear", cp.reshape(lhs, (7, 1), order="C"), 1e-6, [segment] * 7)
        known_rows[frame] = rows
        known_values[frame] = values
        known[frame] = cp.Parameter((len(rows), 3), name=f"known_{frame}")
        hard.append(Y[rows] == known[frame])

    stretch = 0
    for knee, foot in FOOT_OF.items():
        S_F, S_K, segments = breakpoint_restrictions(pieces[foot], pieces[knee], order, planned.sequence.times)
        link = cp.Variable((S_F.shape[0], 3), name=f"link_{foot}")
        hard.append(link == S_F @ control[foot] - S_K @ control[knee])
        families.add("rigid link", foot, "norm", link, link_length[foot], segments)
        # the relaxed link ||x_F − x_K|| <= l lets the knee sag onto the foot: penalise every
        # difference control point whose extent along the standing shin direction (ankle → knee)
        # falls below STRETCH_FRACTION of the link, the Bézier counterpart of barrier (8)
        shin = np.asarray(planned.start[knee]) - np.asarray(planned.start[foot])
        extent = link @ (-shin / np.linalg.norm(shin))
        stretch = stretch + cp.sum(cp.pos(STRETCH_FRACTION * link_length[foot] - extent))

    cost = sum(cp.sum_squares(jerk_factor(pieces[f], order, options.derivative_weights) @ control[f]) for f in FRAMES)
    cost = cost + options.stretch_weight * stretch
    problem = cp.Problem(cp.Minimize(cost), families.strict() + hard)
    built = BezierProblem(problem, control, known, known_rows, known_values, pieces, families, hard, order)
    built.set_known(planned)
    return built
