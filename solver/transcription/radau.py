"""Flipped Legendre–Gauss–Radau collocation (Section 5.5): Radau IIA points on (0, 1].

A state of degree d on an interval is the Lagrange polynomial through its start value and the
values at the d collocation points τ_1 < … < τ_d = 1; its derivative at the collocation points
is D·(x_0, …, x_d) with the matrix below.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=8)
def radau_points(degree: int) -> tuple[float, ...]:
    """The Radau IIA nodes: roots of P_d − P_{d−1} mapped to (0, 1], flipped so τ_d = 1."""
    if not isinstance(degree, int) or degree < 1:
        raise ValueError(f"degree: must be a positive integer, got {degree!r}")
    from numpy.polynomial import legendre as L

    c = np.zeros(degree + 1)
    c[degree], c[degree - 1] = 1.0, -1.0  # P_d − P_{d−1} vanishes at x = 1 and the flipped LGR points
    roots = np.real(L.legroots(c)) if degree > 1 else np.array([1.0])
    return tuple(float(t) for t in np.sort((1 + roots) / 2))


@lru_cache(maxsize=8)
def differentiation_matrix(degree: int) -> np.ndarray:
    """D[k, m] = ℓ_m'(τ_k) for the nodes (0, τ_1, …, τ_d), k = 1..d (rows), m = 0..d."""
    nodes = np.array((0.0, *radau_points(degree)))
    n = len(nodes)
    D = np.zeros((n, n))
    for m in range(n):
        others = [nodes[j] for j in range(n) if j != m]
        denom = float(np.prod([nodes[m] - o for o in others]))
        poly = np.poly1d(np.poly1d(others, r=True).coeffs / denom)
        D[:, m] = np.polyder(poly)(nodes)
    return D[1:, :]


def interpolate(degree: int, values: np.ndarray, s: float) -> np.ndarray:
    """The interval's polynomial (values at 0, τ_1..τ_d in the rows) at s ∈ [0, 1]."""
    nodes = np.array((0.0, *radau_points(degree)))
    w = np.array([np.prod([(s - nodes[j]) / (nodes[m] - nodes[j]) for j in range(len(nodes)) if j != m])
                  for m in range(len(nodes))])
    return w @ values
