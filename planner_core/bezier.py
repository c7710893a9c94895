"""Bézier curves in the Bernstein basis: the linear maps the kinematic OCP is built from.

A piece of degree n on [t0, t1] has control points P (n+1 × 3) and position
x(t) = Σ_k B_{k,n}(s) P_k with s = (t − t0) / (t1 − t0). Everything here is a matrix acting on P,
so constraints written with it stay linear in the control points.
"""

from __future__ import annotations

from functools import lru_cache
from math import comb

import numpy as np


def bernstein(degree: int, s) -> np.ndarray:
    """Basis values B_{k,n}(s), shape (len(s), n+1), for s in [0, 1]."""
    s = np.atleast_1d(np.asarray(s, dtype=float))[:, None]
    k = np.arange(degree + 1)[None, :]
    coefficients = np.array([comb(degree, i) for i in range(degree + 1)], dtype=float)[None, :]
    return coefficients * s**k * (1.0 - s) ** (degree - k)


@lru_cache(maxsize=64)
def difference_matrix(degree: int, order: int) -> np.ndarray:
    """D (n+1−order × n+1): control points of the `order`-th derivative of a unit-duration piece.

    For a piece of duration T the derivative's control points are D @ P / T**order.
    """
    D = np.eye(degree + 1)
    for r in range(order):
        n = degree - r
        step = np.zeros((n, n + 1))
        step[np.arange(n), np.arange(n)] = -n
        step[np.arange(n), np.arange(n) + 1] = n
        D = step @ D
    D.setflags(write=False)
    return D


@lru_cache(maxsize=64)
def gram_matrix(degree: int) -> np.ndarray:
    """G (n+1 × n+1) with G_ij = ∫_0^1 B_i B_j ds = C(n,i) C(n,j) / ((2n+1) C(2n, i+j))."""
    n = degree
    G = np.array([[comb(n, i) * comb(n, j) / ((2 * n + 1) * comb(2 * n, i + j)) for j in range(n + 1)] for i in range(n + 1)])
    G.setflags(write=False)
    return G


def restriction_matrix(degree: int, s0: float, s1: float) -> np.ndarray:
    """R (n+1 × n+1): control points of the same curve restricted to [s0, s1] ⊂ [0, 1], re-parametrised.

    Built by evaluating the basis at Chebyshev-like nodes of [s0, s1] and solving the (exact)
    interpolation: the restricted piece is the same polynomial, so R is exact up to rounding.
    """
    nodes = np.linspace(0.0, 1.0, degree + 1)
    local = bernstein(degree, nodes)                 # local basis at the nodes
    original = bernstein(degree, s0 + (s1 - s0) * nodes)
    return np.linalg.solve(local, original)


def evaluate(control_points: np.ndarray, s, order: int = 0, duration: float = 1.0) -> np.ndarray:
    """Position (order 0) or derivative of the piece at local parameters s ∈ [0, 1]."""
    degree = len(control_points) - 1
    if order > degree:
        return np.zeros((np.size(s), control_points.shape[1]))
    points = difference_matrix(degree, order) @ control_points / duration**order
    return bernstein(degree - order, s) @ points
