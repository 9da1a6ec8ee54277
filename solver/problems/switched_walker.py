"""The switched simplest walker (7.13) of Section 7.1: the walk with a free sequence of modes.

Modes 1 (left foot fixed) and 2 (right foot fixed); the jump into mode j is the impact with the
new stance foot (so the omniscient jumps Δ_{j1 j2} = Δ^{j2}); constraints (7.3)–(7.8),
objective (7.12), ε_c = 1/20, ε_p = 1/10 (Section 7.1.4); masses 1 kg, legs 1 m (7.1.1).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..summaries import Progress, SwitchedSummary, SwitchedTrajectory
from ..switched.homotopy import solve_switched
from ..switched.problem import Discretisation, HomotopyOptions, SwitchedProblem, SwitchedResult
from ..transcription.radau import radau_points
from .simplest_walker import NQ, WalkerParameters, build

EPS_C = 1 / 20
EPS_P = 1 / 10
T_F_THESIS = 5.436
"""Section 7.1.6: the duration of the walk the homotopy ends with."""


def walker_problem(indicators: str = "omniscient", p: WalkerParameters | None = None) -> SwitchedProblem:
    p = p or WalkerParameters(M=1.0, m=1.0, leg=1.0)
    dyn = build(p)
    xs = ca.SX.sym("x", 2 * NQ)
    feet = dyn.feet(xs)
    q, qd = xs[:NQ], xs[NQ:]
    # Foot velocities: ẋ_j = ẋ_h − l cos φ_j φ̇_j, ẏ_j = ẏ_h + l sin φ_j φ̇_j.
    vel = [ca.vertcat(qd[0] - p.leg * ca.cos(q[i]) * qd[i], qd[1] + p.leg * ca.sin(q[i]) * qd[i]) for i in (2, 3)]
    c = [ca.Function(f"c{j + 1}", [xs], [ca.vertcat(feet[2 * j + 1], vel[j])]) for j in range(2)]  # (7.7), (7.8)
    into = {0: dyn.impact[0], 1: dyn.impact[1]}
    jumps: dict[tuple[int, int] | int, ca.Function]
    if indicators == "omniscient":
        jumps = {(0, 1): into[1], (1, 0): into[0]}
    elif indicators == "subsequent":
        jumps = {0: into[0], 1: into[1]}
    elif indicators == "involved":
        # Δ_{12} = Δ_{21} is what the involved indicators need; the walker's impacts differ by
        # the new stance foot, so this variant is not the walker's physics (Section 5.4.2).
        raise ValueError("indicators: 'involved' needs Δ_j1j2 = Δ_j2j1, which the walker's impacts are not")
    else:
        raise ValueError(f"indicators: expected omniscient, involved or subsequent, got {indicators!r}")

    def path(x: ca.MX, u: ca.MX) -> ca.MX:
        f = dyn.feet(x)
        return ca.vertcat(f[1] + EPS_P, f[3] + EPS_P, x[1] - 0.8)  # (7.6)

    def boundary(x0: ca.MX, x1: ca.MX) -> tuple[ca.MX, np.ndarray, np.ndarray]:
        f0 = dyn.feet(x0)
        r = ca.vertcat(
            x0[0], f0[1], f0[3],  # (7.3a)
            x0[1],  # (7.3b)
            f0[0] - f0[2],  # (7.3c)
            x0[2], x0[3],  # (7.3d)
            x0[4:8],  # (7.3e)
            x1[0],  # (7.4)
            x0[2] - x1[2], x0[3] - x1[3], x0[4:8] - x1[4:8],  # (7.5)
        )
        lb = np.array([0, 0, 0, 0, 0.2, -math.pi, -math.pi, -5, -5, -5, -5, 1.8] + [-EPS_C] * 6)
        ub = np.array([0, 0, 0, np.inf, 0.8, math.pi, math.pi, 5, 5, 5, 5, np.inf] + [EPS_C] * 6)
        return r, lb, ub

    big = np.full(2 * NQ, 1e3)
    return SwitchedProblem(
        n_modes=2, nx=2 * NQ, nu=2, dynamics=list(dyn.ode), jumps=jumps, mode_constraints=c,
        lagrange=lambda x, u: ca.sumsqr(u), path=path, boundary=boundary,
        x_bounds=(-big, big), u_bounds=(np.full(2, -50.0), np.full(2, 50.0)), T_bounds=(0.0, 50.0),
        switch_cost=1.0, indicators=indicators,
    )


def kinematic_walk(s: float, steps: int, distance: float = 2.0, T: float = 5.4, eps: float = 1e-4) -> np.ndarray:
    """x at s ∈ [0, 1] of a kinematic walk: ``steps`` stance phases, the stance leg straight, the
    swing foot moving along the ground from behind to in front; velocities by central differences."""
    stride = distance / steps

    def q(s: float) -> np.ndarray:
        k = min(int(s * steps), steps - 1)
        xh = distance * s
        stance = stride * (k + 0.5)
        swing = stance - stride + 2 * stride * (s * steps - k)
        ph_st = math.asin(max(-0.99, min(0.99, xh - stance)))
        ph_sw = math.asin(max(-0.99, min(0.99, xh - swing)))
        left, right = (ph_st, ph_sw) if k % 2 == 0 else (ph_sw, ph_st)
        return np.array([xh, math.cos(ph_st), left, right])

    lo, hi = max(s - eps, 0.0), min(s + eps, 1.0)
    return np.concatenate([q(s), (q(hi) - q(lo)) / (hi - lo) / T])


def walking_guess(n_intervals: int = 20, steps: int = 4, distance: float = 2.0, T: float = 5.4,
                  degree: int = 3) -> Discretisation:
    """``kinematic_walk`` on the equidistant grid; modes alternate 1, 2, …; controls zero."""
    if not isinstance(steps, int) or not 1 <= steps <= n_intervals:
        raise ValueError(f"steps: need an integer in [1, {n_intervals}], got {steps!r}")
    h = np.full(n_intervals, 1.0 / n_intervals)
    nodes = np.array((0.0, *radau_points(degree)))

    def full(s: float) -> np.ndarray:
        return kinematic_walk(s, steps, distance, T)

    X, Z, U, A = [], [], [], []
    t = 0.0
    for i in range(n_intervals):
        X.append(np.array([full(t + h[i] * tau) for tau in nodes]))
        Z.append(np.zeros(degree + 1))
        U.append(np.zeros((2, 2)))
        mode = min(int((t + 0.5 * h[i]) * steps), steps - 1) % 2
        A.append(np.array([1.0, 0.0]) if mode == 0 else np.array([0.0, 1.0]))
        t += h[i]
    return Discretisation(h, np.array(X), np.array(Z), np.array(U), np.array(A), T)


WALKER_OPTIONS = HomotopyOptions(theta_upper_bounds=True)
"""Section 7.1.5's γ₀ = 5e-3, ρ = 0.5, γ_acc = 1e-5, cubic states, IPOPT tol 1e-6; θ bounded above
by its min: with the lower bounds (5.10) alone the NLP set θ₂₁ ≈ 0.4 between two intervals of
mode 2, a partial impact without a switch paid for by π·θ (the non-physical jump Section 5.7
warns of), and the homotopy ended with max min(θ, 1 − θ) = 0.48."""


def walker_checks(s: Discretisation, theta: np.ndarray, p: WalkerParameters | None = None,
                  degree: int = 3) -> dict[str, float]:
    """Physics of the final iterate: distance (7.4), cyclicity (7.5), ground (7.6) at every
    collocation point, the stance foot at rest (7.7)/(7.8), and jumps only where the mode switches."""
    p = p or WalkerParameters(M=1.0, m=1.0, leg=1.0)
    dyn = build(p)
    x0, x1 = s.X[0][0], s.X[-1][-1]
    feet = np.array([[np.asarray(dyn.feet(x)).ravel() for x in Xi] for Xi in s.X])  # N × (d+1) × 4
    stance = np.argmax(s.A, axis=1)
    drift = []
    for i, Xi in enumerate(s.X):
        j = stance[i]
        q, qd = Xi[0][:NQ], Xi[0][NQ:]
        vel = (qd[0] - p.leg * np.cos(q[2 + j]) * qd[2 + j], qd[1] + p.leg * np.sin(q[2 + j]) * qd[2 + j])
        drift.append(max(abs(feet[i, 0, 2 * j + 1]), *map(abs, vel)))
    switch = stance[1:] != stance[:-1]
    jumps = np.array([np.max(np.abs(s.X[i + 1][0] - s.X[i][-1])) for i in range(len(s.X) - 1)])
    e_before = np.array([float(dyn.energy(s.X[i][-1])) for i in range(len(s.X) - 1)])
    e_after = np.array([float(dyn.energy(s.X[i + 1][0])) for i in range(len(s.X) - 1)])
    cyc = np.concatenate([[x0[2] - x1[2], x0[3] - x1[3]], x0[4:8] - x1[4:8]])
    return {
        "x_h_end_m": float(x1[0]),
        "cyclicity_max_abs": float(np.max(np.abs(cyc))),
        "min_foot_height_m": float(np.min(feet[:, :, [1, 3]])),
        "min_head_height_m": float(np.min(s.X[:, :, 1])),
        "stance_foot_max_abs": float(max(drift)),
        "jump_without_switch_max_abs": float(np.max(jumps[~switch], initial=0.0)),
        "impact_energy_change_max_J": float(np.max(e_after[switch] - e_before[switch], initial=-np.inf)),
        "theta_without_switch_max": float(np.max(theta[~switch], initial=0.0)),
    }


def switched_walker(indicators: str = "omniscient", opts: HomotopyOptions | None = None,
                    progress: Progress | None = None, steps: int = 4) -> SwitchedResult:
    """Section 7.1.6: the homotopy from γ₀ = 5e-3 on N = 20 intervals, from a kinematic guess of
    ``steps`` stance phases; the result carries ``walker_checks`` of its final iterate."""
    opts = opts or WALKER_OPTIONS
    res, s = solve_switched(walker_problem(indicators), walking_guess(steps=steps, degree=opts.degree), opts, progress)
    if res.iterations and not math.isnan(res.t_f):
        res.checks = walker_checks(s, np.array(res.theta), degree=opts.degree)
    return res


def switched_summary(res: SwitchedResult) -> SwitchedSummary:
    """The CLI's and the service's JSON of a switched-walker run."""
    its = list(res.iterations)
    return {
        "status": res.status, "reason": res.reason,
        "t_f": res.t_f, "t_f_thesis": T_F_THESIS, "objective": res.objective, "effort": res.effort,
        "switches": res.switches, "steps": len(res.mode_sequence), "mode_sequence": res.mode_sequence,
        "max_fractional_alpha": res.max_fractional_alpha, "max_fractional_theta": res.max_fractional_theta,
        "homotopy_iterations": len(res.iterations), "iterations": its, "checks": res.checks,
        "wall_s": res.wall_s,
    }


def switched_trajectory(res: SwitchedResult) -> SwitchedTrajectory:
    """Grid, modes, α, θ, states before and after each grid point, controls: Fig. 7.3 and 7.4."""
    return {"grid": res.grid, "modes": res.modes, "alpha": res.alpha, "theta": res.theta,
            "states": res.states, "states_after": res.states_after, "controls": res.controls, "t_f": res.t_f}
