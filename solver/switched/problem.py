"""A switched OCP with switching costs and jumps (5.1), its homotopy options and its results.

Time-transformed to [0, 1] with the duration T as the constant state z₂ and the Lagrange term
as the state z₁ (Section 2.3.3, (7.10)): min z₁(1) + T + π·(switching costs).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..summaries import SwitchedIteration
from .indicators import INDICATORS, Jumps


@dataclass
class SwitchedProblem:
    """min ∫ L dt + T + π·Σθ over modes, controls and the duration T (5.1), (7.12)."""

    n_modes: int
    nx: int
    nu: int
    dynamics: list[ca.Function]
    """f_j(x, u) in physical time, one per mode."""
    jumps: Jumps
    """Keys as ``indicators.aggregated_jump`` expects for ``indicators``."""
    mode_constraints: list[ca.Function]
    """c_j(x) = 0 while in mode j: vanishing constraints at the grid points (5.19)."""
    lagrange: Callable[[Any, Any], Any]
    """L(x, u), integrated over physical time."""
    path: Callable[[Any, Any], Any]
    """d(x, u) ≥ 0 at the grid points after the first."""
    boundary: Callable[[Any, Any], tuple[Any, Any, Any]]
    """(x(0), x(1)) → (r, lb, ub)."""
    x_bounds: tuple[np.ndarray, np.ndarray]
    u_bounds: tuple[np.ndarray, np.ndarray]
    T_bounds: tuple[float, float] = (0.0, 100.0)
    switch_cost: float = 1.0
    """π of the relaxed switching costs π·Σθ."""
    indicators: str = "omniscient"

    def __post_init__(self) -> None:
        if not isinstance(self.n_modes, int) or self.n_modes < 2:
            raise ValueError(f"n_modes: a switched system needs at least two modes, got {self.n_modes!r}")
        if len(self.dynamics) != self.n_modes:
            raise ValueError(f"dynamics: need one right-hand side per mode ({self.n_modes}), got {len(self.dynamics)}")
        if len(self.mode_constraints) != self.n_modes:
            raise ValueError(f"mode_constraints: need one per mode ({self.n_modes}), got {len(self.mode_constraints)}")
        if self.indicators not in INDICATORS:
            raise ValueError(f"indicators: expected one of {', '.join(INDICATORS)}, got {self.indicators!r}")
        if not (math.isfinite(self.switch_cost) and self.switch_cost >= 0):
            raise ValueError(f"switch_cost: must be a non-negative number, got {self.switch_cost!r}")
        x = ca.SX.sym("x", self.nx)
        for key, jump in self.jumps.items():
            out = jump(x)
            if not hasattr(out, "shape") or tuple(out.shape) != (self.nx, 1):
                got = getattr(out, "shape", None)
                raise ValueError(f"jumps[{key!r}]: must map R^{self.nx} to R^{self.nx}, got shape {got}")


@dataclass(frozen=True)
class HomotopyOptions:
    """Section 5.7 and 7.1.5: γ₀, ρ of (5.22), γ_acc, the collocation degree, IPOPT's tol."""

    gamma0: float = 5e-3
    rho: float = 0.5
    gamma_acc: float = 1e-5
    degree: int = 3
    tol: float = 1e-6
    max_iter: int = 3000
    max_intervals: int = 2000
    max_infeasible_refinements: int = 3
    """Section 5.7: an infeasible NLP is refined and solved again with the same γ, this often."""
    integrality_penalty: float = 0.0
    """π₂ of (5.23); 0 leaves it out."""
    theta_upper_bounds: bool = False
    """Also θ ≤ both arguments of its min, so θ equals the indicator (5.11)/(5.13)/(5.15)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.gamma0, (int, float)) and math.isfinite(self.gamma0) and self.gamma0 > 0):
            raise ValueError(f"gamma0: must be a positive number, got {self.gamma0!r}")
        if not (isinstance(self.rho, (int, float)) and 0 < self.rho < 1):
            raise ValueError(f"rho: must lie in (0, 1), got {self.rho!r}")
        if not 0 < self.gamma_acc < self.gamma0:
            raise ValueError(f"gamma_acc: must lie in (0, gamma0), got {self.gamma_acc!r}")
        if not isinstance(self.degree, int) or self.degree < 1:
            raise ValueError(f"degree: must be a positive integer, got {self.degree!r}")
        if not self.integrality_penalty >= 0:
            raise ValueError(f"integrality_penalty: must be non-negative, got {self.integrality_penalty!r}")


@dataclass
class Discretisation:
    """A grid on [0, 1] and the values on it: the iterate that is refined and warm-started."""

    h: np.ndarray
    X: np.ndarray
    """N × (d+1) × nx: interval start and collocation values (cubic for the walker)."""
    Z: np.ndarray
    """N × (d+1): the Lagrange state z₁."""
    U: np.ndarray
    """N × 2 × nu: the control at the start and the end of each interval (piecewise linear (5.18))."""
    A: np.ndarray
    """N × n: the relaxed modes a^i ∈ conv(Sⁿ) (5.7)."""
    T: float
    """The duration z₂."""


Iteration = SwitchedIteration
"""One NLP of the homotopy (its JSON form is the record itself)."""


@dataclass
class SwitchedResult:
    status: str
    """success, fractional (the homotopy ended with non-binary modes) or failed."""
    reason: str
    t_f: float
    objective: float
    effort: float
    """∫ ‖u‖² dt."""
    switches: int
    mode_sequence: list[int]
    max_fractional_alpha: float
    max_fractional_theta: float
    iterations: list[Iteration] = field(default_factory=list)
    grid: list[float] = field(default_factory=list)
    """Grid points on [0, 1]."""
    modes: list[int] = field(default_factory=list)
    """The mode (1-based) of each interval."""
    theta: list[list[float]] = field(default_factory=list)
    """θ at each inner grid point."""
    alpha: list[list[float]] = field(default_factory=list)
    states: list[list[float]] = field(default_factory=list)
    """x at each grid point; at an inner point the value before the jump."""
    states_after: list[list[float]] = field(default_factory=list)
    """x at each grid point after the jump (x⁺ of the interval that starts there)."""
    controls: list[list[float]] = field(default_factory=list)
    """u at the start of each interval, then at the end of the last."""
    wall_s: float = 0.0
    checks: dict[str, float] = field(default_factory=dict)
    """The problem's own physics checks of the final iterate."""


def frac(v: np.ndarray) -> float:
    """max min(v, 1 − v), clipped at 0: 0 for binary values (Fig. 7.5's measure)."""
    v = np.asarray(v, dtype=float)
    return float(max(0.0, np.max(np.minimum(v, 1 - v)))) if v.size else 0.0
