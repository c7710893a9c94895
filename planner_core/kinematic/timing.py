"""Time distribution: each frame's share of a segment per region, in proportion to path length.

Within segment j a frame's polygonal edges are grouped into runs of consecutive edges in the same
region; each run becomes one Bézier piece whose duration is the segment's duration times the run's
share of the frame's path length in that segment (at least `min_fraction`, so that no piece is too
short to turn). Zero-length runs merge into a neighbour: their points lie in both regions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import FRAMES
from ..sequence import MotionSequence
from .layout import Layout


@dataclass(frozen=True)
class PieceSpec:
    frame: str
    segment: int
    t0: float
    t1: float
    region: int
    role: str               # role of the frame in the segment: fixed / motion / free
    last_in_segment: bool


def distribute_time(
    sequence: MotionSequence, layout: Layout, paths: dict[str, np.ndarray], min_fraction: float = 0.15
) -> dict[str, list[PieceSpec]]:
    times = sequence.times
    starts = layout.segment_start
    pieces: dict[str, list[PieceSpec]] = {}
    for frame in FRAMES:
        edge_regions = layout.frames[frame].edge_regions
        path = paths[frame]
        frame_pieces: list[PieceSpec] = []
        for j, segment in enumerate(sequence.segments):
            role = segment.role(frame)
            edges = range(starts[j] + 1, starts[j + 1] + 1)
            runs: list[list] = []  # [region, length]
            for e in edges:
                length = float(np.linalg.norm(path[e] - path[e - 1]))
                region = edge_regions[e - 1]
                if runs and runs[-1][0] == region:
                    runs[-1][1] += length
                else:
                    runs.append([region, length])
            if role == "fixed":
                runs = [[runs[0][0], 0.0]]
            runs = merge_short(runs, tol=1e-4)
            shares = np.array([max(length, 0.0) for _, length in runs])
            shares = shares / shares.sum() if shares.sum() > 1e-9 else np.full(len(runs), 1.0 / len(runs))
            shares = np.maximum(shares, min_fraction if len(runs) > 1 else 1.0)
            shares = shares / shares.sum()
            bounds = times[j] + np.concatenate([[0.0], np.cumsum(shares)]) * segment.duration
            bounds[-1] = times[j + 1]
            for k, (region, _) in enumerate(runs):
                frame_pieces.append(PieceSpec(frame, j, float(bounds[k]), float(bounds[k + 1]), int(region), role, k == len(runs) - 1))
        pieces[frame] = merge_fixed(frame_pieces)
    return pieces


def merge_fixed(pieces: list[PieceSpec]) -> list[PieceSpec]:
    """One constant piece for consecutive fixed segments in the same region: the frame does not
    move, and fewer pieces mean fewer breakpoints and rows in the Bézier OCP."""
    merged: list[PieceSpec] = []
    for piece in pieces:
        previous = merged[-1] if merged else None
        if previous is not None and previous.role == piece.role == "fixed" and previous.region == piece.region:
            merged[-1] = PieceSpec(previous.frame, previous.segment, previous.t0, piece.t1, previous.region, "fixed", True)
        else:
            merged.append(piece)
    return merged


def merge_short(runs: list[list], tol: float) -> list[list]:
    """Drop zero-length runs (keeping at least one)."""
    kept = [run for run in runs if run[1] > tol]
    return kept if kept else [runs[0]]
