"""Switching indicators of Chapter 5: their minimal values φ, their relaxations and jumps.

For mode vectors b = a^i, c = a^{i+1} ∈ conv(Sⁿ) on adjacent grid intervals (Section 5.4.4):

  φ_omni(b, c) = Σ_{j1≠j2} min(b_j1, c_j2)                 (5.11), from (5.10)
  φ_inv(b, c)  = ½ Σ_j min(b_j + c_j, 2 − b_j − c_j)       (5.13), from (5.12)
  φ_subs(b, c) = Σ_j min(c_j, 1 − b_j)                     (5.15), from (5.14)

In the NLP the min is relaxed: θ ≥ β·(first) + (1 − β)·(second), β ∈ [0, 1] (5.10), (5.12),
(5.14), and the switching costs π·Σθ make θ equal the min at a solution. Each indicator comes
with its aggregated jump function: (5.5) for omni, the symmetric product form of Section 5.4.2
for involved, the after-switch form of Section 5.4.3 for subsequent.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import casadi as ca
import numpy as np

INDICATORS = ("omniscient", "involved", "subsequent")

Jumps: TypeAlias = Mapping[Any, Callable[[Any], Any]]
"""Jump functions x⁻ → x⁺, keyed as ``aggregated_jump`` expects for the indicators: (j1, j2) or j."""


def check_modes(b: Sequence[float], c: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Two points of conv(Sⁿ) of the same dimension n ≥ 2, else ValueError."""
    bv, cv = np.asarray(b, dtype=float), np.asarray(c, dtype=float)
    if bv.shape != cv.shape or bv.ndim != 1 or bv.size < 2:
        raise ValueError(f"modes: need two vectors of the same length n ≥ 2, got {bv.shape} and {cv.shape}")
    for name, v in (("b", bv), ("c", cv)):
        if np.any(v < -1e-12) or abs(v.sum() - 1) > 1e-9:
            raise ValueError(f"{name}: must lie in conv(Sⁿ) (non-negative, summing to 1), got {v.tolist()}")
    return bv, cv


def phi_omni(b: Sequence[float], c: Sequence[float]) -> float:
    """(5.11): Σ_{j1≠j2} min(b_j1, c_j2)."""
    bv, cv = check_modes(b, c)
    m = np.minimum.outer(bv, cv)
    return float(m.sum() - np.trace(m))


def phi_inv(b: Sequence[float], c: Sequence[float]) -> float:
    """(5.13): ½ Σ_j min(b_j + c_j, 2 − b_j − c_j)."""
    bv, cv = check_modes(b, c)
    return float(0.5 * np.sum(np.minimum(bv + cv, 2 - bv - cv)))


def phi_subs(b: Sequence[float], c: Sequence[float]) -> float:
    """(5.15): Σ_j min(c_j, 1 − b_j)."""
    bv, cv = check_modes(b, c)
    return float(np.sum(np.minimum(cv, 1 - bv)))


PHI: dict[str, Callable[[Sequence[float], Sequence[float]], float]] = {
    "omniscient": phi_omni, "involved": phi_inv, "subsequent": phi_subs,
}


@dataclass(frozen=True)
class Relaxation:
    """Variables and constraints of one indicator at one inner grid point, and its cost."""

    theta: ca.MX
    beta: ca.MX
    g: ca.MX
    """g ≥ 0: θ − [β·first + (1 − β)·second] (5.10)/(5.12)/(5.14)."""
    cost: ca.MX
    """The relaxed switching cost contributed by this grid point (without π)."""
    upper: ca.MX
    """≥ 0 when θ is also bounded above: (first − θ, second − θ), so that θ equals the min."""


def relaxation(kind: str, n: int, a: ca.MX, a_next: ca.MX, name: str = "") -> Relaxation:
    """The relaxed indicator between mode vectors ``a`` = a^i and ``a_next`` = a^{i+1}."""
    if kind not in INDICATORS:
        raise ValueError(f"indicators: expected one of {', '.join(INDICATORS)}, got {kind!r}")
    if n < 2:
        raise ValueError(f"modes: a switched system needs at least two modes, got {n}")
    m = n * (n - 1) if kind == "omniscient" else n
    th, be = ca.MX.sym(f"theta{name}", m), ca.MX.sym(f"beta{name}", m)
    first, second = min_terms(kind, n, a, a_next)
    rhs = be * first + (1 - be) * second  # (5.10), (5.12), (5.14)
    cost = 0.5 * ca.sum1(th) if kind == "involved" else ca.sum1(th)
    return Relaxation(th, be, th - rhs, cost, ca.vertcat(first - th, second - th))


def min_terms(kind: str, n: int, b: Any, c: Any) -> tuple[Any, Any]:
    """The two arguments of each min in (5.11), (5.13), (5.15), one row per indicator."""
    if kind == "omniscient":
        pairs = [(j1, j2) for j1 in range(n) for j2 in range(n) if j1 != j2]
        return ca.vertcat(*[b[j1] for j1, _ in pairs]), ca.vertcat(*[c[j2] for _, j2 in pairs])
    if kind == "involved":
        return ca.vertcat(*[b[j] + c[j] for j in range(n)]), ca.vertcat(*[2 - b[j] - c[j] for j in range(n)])
    return ca.vertcat(*[c[j] for j in range(n)]), ca.vertcat(*[1 - b[j] for j in range(n)])


def aggregated_jump(kind: str, n: int, jumps: Jumps, x: Any, z: Any) -> Any:
    """x⁺ from x⁻ and the indicators z of one grid point.

    omniscient (5.5): Σ_{j1≠j2} z_{j1j2} Δ_{j1j2}(x) + (1 − Σ z) x, ``jumps[(j1, j2)]``;
    involved (Section 5.4.2, Δ_{j1j2} = Δ_{j2j1}): Σ_{j1<j2} z_j1 z_j2 Δ_{j1j2}(x) + (1 − Σ z_j1 z_j2) x;
    subsequent (Section 5.4.3, Δ depends on the new mode): Σ_j z_j Δ^j(x) + (1 − Σ z_j) x, ``jumps[j]``.
    """
    if kind == "omniscient":
        pairs = [(j1, j2) for j1 in range(n) for j2 in range(n) if j1 != j2]
        _need(jumps, pairs)
        return sum(z[k] * jumps[p](x) for k, p in enumerate(pairs)) + (1 - sum(z[k] for k in range(len(pairs)))) * x
    if kind == "involved":
        pairs = [(j1, j2) for j1 in range(n) for j2 in range(n) if j1 < j2]
        _need(jumps, pairs)
        w = [z[j1] * z[j2] for j1, j2 in pairs]
        return sum(wk * jumps[p](x) for wk, p in zip(w, pairs, strict=True)) + (1 - sum(w)) * x
    if kind == "subsequent":
        _need(jumps, list(range(n)))
        return sum(z[j] * jumps[j](x) for j in range(n)) + (1 - sum(z[j] for j in range(n))) * x
    raise ValueError(f"indicators: expected one of {', '.join(INDICATORS)}, got {kind!r}")


def _need(jumps: Jumps, keys: list[Any]) -> None:
    missing = [k for k in keys if k not in jumps]
    if missing:
        raise ValueError(f"jumps: missing jump functions for {missing}")
