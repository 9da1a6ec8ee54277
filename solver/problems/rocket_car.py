"""The state-constrained rocket car (6.9) of Section 6.3.2: closed forms and numerical solves.

Time-transformed, x = (position, velocity), ẋ = T·(x₂, u − p) on [0, 1], x(0) = 0, x₂ ≤ 4,
x₁(1) ≥ 10, x₂(1) ≤ 0, T ≥ 0, u ∈ [−10, 10]; minimise T. p is an unknown constant deceleration.

The numerical problems use direct multiple shooting with piecewise-constant controls and the
exact transition of this linear ODE, so the only discretisation error is the control grid.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

U_MAX = 10.0
V_MAX = 4.0
X_TARGET = 10.0
P_RANGE = (0.0, 9.0)
"""Section 6.3.2 takes Ω_p = [p_l, p_u] ⊆ [0, 9] (for p > 2√21 Remark 6.3 changes the structure)."""


# -- closed forms (Section 6.3.2, Appendix B.2) ------------------------------------------------


def check_box(p_lower: float, p_upper: float) -> None:
    """Ω_p = [p_l, p_u] with 0 ≤ p_l ≤ p_u ≤ 9, else ValueError naming the bound."""
    for name, v in (("lower", p_lower), ("upper", p_upper)):
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ValueError(f"{name}: must be a finite number, got {v!r}")
        if not P_RANGE[0] <= v <= P_RANGE[1]:
            raise ValueError(f"{name}: must lie in [0, 9] (Section 6.3.2), got {v}")
    if p_lower > p_upper:
        raise ValueError(f"lower: must not exceed upper, got [{p_lower}, {p_upper}]")


def t_nominal(p: float) -> float:
    """(6.12) T*(p) = 2.5 + 40/(100 − p²)."""
    return 2.5 + 40.0 / (100.0 - p * p)


def t_training(p_lower: float, p_upper: float) -> float:
    """Training Approach worst case (6.11): T_maxmin(Ω_p) = T*(p_u)."""
    check_box(p_lower, p_upper)
    return t_nominal(p_upper)


def classical_feasible(p_lower: float, p_upper: float) -> bool:
    """(6.10) has feasible points iff p_u ≤ p_l + 8 / (10 + 8/(10 − p_l) + 8/(10 + p_l))."""
    check_box(p_lower, p_upper)
    return p_upper <= p_lower + 8.0 / (10.0 + 8.0 / (10.0 - p_lower) + 8.0 / (10.0 + p_lower)) + 1e-15


def t_classical(p_lower: float, p_upper: float) -> float | None:
    """Classical min-max (6.10): the smallest root of
    g(y) = −½(p_u − p_l) y² + 4y − 8/(10 − p_l) − 8/(10 + p_l) − 10, or None if infeasible."""
    if not classical_feasible(p_lower, p_upper):
        return None
    a = -0.5 * (p_upper - p_lower)
    c = -8.0 / (10.0 - p_lower) - 8.0 / (10.0 + p_lower) - 10.0
    if a == 0.0:
        return -c / 4.0
    disc = max(16.0 - 4.0 * a * c, 0.0)
    roots = ((-4.0 + math.sqrt(disc)) / (2 * a), (-4.0 - math.sqrt(disc)) / (2 * a))
    return min(roots)


# -- numerical solves ---------------------------------------------------------------------------


@dataclass
class RocketCarSolution:
    """A numerical solution of (6.9) at p, or of (6.10) over the scenarios ``p``."""

    status: str
    reason: str
    p: list[float]
    T: float
    u: list[float]
    x: list[list[list[float]]]
    """x[s][k] = (position, velocity) at node k for scenario s."""
    iterations: int
    wall_s: float
    w: list[float] = field(repr=False, default_factory=list)
    lam_g: list[float] = field(repr=False, default_factory=list)
    lam_x: list[float] = field(repr=False, default_factory=list)

    @property
    def success(self) -> bool:
        return self.status == "success"

    @property
    def objective(self) -> float:
        return self.T

    @property
    def p_deg(self) -> list[float]:
        return list(self.p)

    def summary(self) -> dict[str, Any]:
        return {
            "status": self.status, "reason": self.reason, "p": self.p, "T": self.T,
            "objective": self.T, "iterations": self.iterations, "wall_s": self.wall_s,
        }


INFEASIBLE_STATUSES = ("Infeasible_Problem_Detected", "Restoration_Failed")


class RocketCar:
    """(6.9) with p an NLP parameter, or (6.10) for a fixed number of scenarios (6.7): one T and
    one control for every scenario, states per scenario. Built once, solved for any p."""

    def __init__(self, n_intervals: int = 64, scenarios: int = 1, tol: float = 1e-8,
                 max_iter: int = 500) -> None:
        if not isinstance(n_intervals, int) or n_intervals < 2:
            raise ValueError(f"n_intervals: must be an integer ≥ 2, got {n_intervals!r}")
        if not isinstance(scenarios, int) or scenarios < 1:
            raise ValueError(f"scenarios: must be a positive integer, got {scenarios!r}")
        N, S = n_intervals, scenarios
        self.n_intervals, self.scenarios = N, S
        T = ca.MX.sym("T")
        u = ca.MX.sym("u", N)
        X = [ca.MX.sym(f"x{s}", 2, N + 1) for s in range(S)]
        p = ca.MX.sym("p", S)
        h = 1.0 / N
        g, lbg, ubg = [], [], []
        for s in range(S):
            pos, vel = X[s][0, :], X[s][1, :]
            a = T * (u.T - p[s])
            # (6.9b) exact transition for constant u on each interval.
            g += [pos[1:] - (pos[:-1] + T * h * vel[:-1] + 0.5 * h * h * T * a),
                  vel[1:] - (vel[:-1] + h * a)]
            lbg += [np.zeros(N)] * 2
            ubg += [np.zeros(N)] * 2
            g += [X[s][:, 0]]  # (6.9c) x(0) = 0
            lbg += [np.zeros(2)]
            ubg += [np.zeros(2)]
            g += [vel[1:]]  # (6.9d) velocity is linear on each interval: the nodes suffice
            lbg += [np.full(N, -np.inf)]
            ubg += [np.full(N, V_MAX)]
            g += [pos[-1], vel[-1]]  # (6.9e), (6.9f)
            lbg += [np.array([X_TARGET]), np.array([-np.inf])]
            ubg += [np.array([np.inf]), np.array([0.0])]
        w = ca.vertcat(T, u, *[ca.vec(x) for x in X])
        nw = w.numel()
        self._lbw = np.full(nw, -np.inf)
        self._ubw = np.full(nw, np.inf)
        self._lbw[0] = 0.0  # (6.9g)
        self._lbw[1:N + 1] = -U_MAX  # (6.9h)
        self._ubw[1:N + 1] = U_MAX
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._solver = ca.nlpsol(
            "rocket_car", "ipopt", {"x": w, "p": p, "f": T, "g": ca.vertcat(*[ca.vec(e) for e in g])},
            {"ipopt.tol": tol, "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
             "ipopt.max_iter": max_iter},
        )

    def initial_guess(self, p: list[float]) -> np.ndarray:
        """Accelerate, hold v = 2, brake: feasible-looking for any p ∈ [0, 9]."""
        N, S = self.n_intervals, self.scenarios
        T = 8.0
        t = np.linspace(0, 1, N + 1)
        vel = np.clip(np.minimum(8 * t, 8 * (1 - t)), 0, 2.0) * T / 8
        pos = np.concatenate([[0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) / N * T)])
        u = np.zeros(N)
        x = np.column_stack([pos, vel]).ravel()
        return np.concatenate([[T], u, np.tile(x, S)])

    def check_p(self, p: list[float] | tuple[float, ...] | float, field_name: str = "p") -> list[float]:
        """One value per scenario, each in [0, 9]; ValueError naming ``field_name`` otherwise."""
        ps = [float(p)] if isinstance(p, (int, float)) else [float(v) for v in p]
        if len(ps) != self.scenarios:
            raise ValueError(f"{field_name}: expected {self.scenarios} value(s), got {len(ps)}")
        for v in ps:
            if not (math.isfinite(v) and P_RANGE[0] <= v <= P_RANGE[1]):
                raise ValueError(f"{field_name}: must lie in [0, 9] (Section 6.3.2), got {v}")
        return ps

    def solve(
        self, p: list[float] | tuple[float, ...] | float, guess: RocketCarSolution | None = None
    ) -> RocketCarSolution:
        """Solve at the scenario values p (one per scenario)."""
        ps = self.check_p(p)
        args: dict[str, Any] = {"p": ps, "lbx": self._lbw, "ubx": self._ubw, "lbg": self._lbg, "ubg": self._ubg}
        if guess is not None and len(guess.w) == len(self._lbw):
            args["x0"], args["lam_g0"], args["lam_x0"] = guess.w, guess.lam_g, guess.lam_x
        else:
            args["x0"] = self.initial_guess(ps)
        t0 = time.perf_counter()
        res = self._solver(**args)
        st = self._solver.stats()
        wall = time.perf_counter() - t0
        w = np.asarray(res["x"]).ravel()
        N = self.n_intervals
        gviol = np.asarray(res["g"]).ravel()
        viol = float(max(np.max(np.maximum(self._lbg - gviol, 0)), np.max(np.maximum(gviol - self._ubg, 0))))
        ok = bool(st["success"]) and viol < 1e-6
        xs = w[N + 1:].reshape(self.scenarios, N + 1, 2)
        return RocketCarSolution(
            status="success" if ok else ("infeasible" if st["return_status"] in INFEASIBLE_STATUSES else "failed"),
            reason=st["return_status"] if ok or not st["success"] else f"constraint violation {viol:.2e}",
            p=ps, T=float(w[0]), u=w[1:N + 1].tolist(), x=xs.tolist(),
            iterations=int(st["iter_count"]), wall_s=wall,
            w=w.tolist(), lam_g=np.asarray(res["lam_g"]).ravel().tolist(),
            lam_x=np.asarray(res["lam_x"]).ravel().tolist(),
        )
