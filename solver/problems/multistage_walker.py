"""The simplest walker as a multi-stage OCP with a fixed order of phases (Section 4.1.2, Appendix A.2).

Phase k has its own free duration T_k and the dynamics of its stance foot (mode 1, 2, 1, …);
it ends when the swing foot touches the ground from above, y = 0 and ẏ ≤ 0 ((A.9), (A.10)),
and the impact (4.7) into the next mode follows. Each phase is collocated on ``intervals``
equal intervals (cubic states on flipped Radau points, linear controls), as the switched model.

Two set-ups of the same walker (masses 1 kg, legs 1 m):
- ``appendix_a2``: the gait cycle of A.2, two phases, (A.5), x_end = l, exact cyclicity (A.11),
  (A.12) after the second impact, objective (A.13) γ T₂ + (1 − γ) ∫ u²;
- ``fixed_order``: the task of (7.13) — (7.3)–(7.6), x_h(t_f) ≥ 1.8, cyclic within ε_c, objective
  (7.9) ∫ u² + t_f + |S| — with the phase order fixed in advance, for the comparison with the
  switched model, whose order is free.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..transcription.radau import differentiation_matrix, radau_points
from .simplest_walker import NQ, WalkerParameters, build
from .switched_walker import kinematic_walk, walker_problem


@dataclass
class MultiStageResult:
    status: str
    reason: str
    setup: str
    steps: int
    """Stance phases."""
    switches: int
    mode_sequence: list[int]
    phase_durations: list[float]
    t_f: float
    effort: float
    """∫ ‖u‖² dt."""
    objective: float
    """The set-up's own objective: (A.13) or (7.9)."""
    objective_7_9: float
    """∫ u² + t_f + switches, comparable with the switched model's (7.12)."""
    x_h_end_m: float
    cyclicity_max_abs: float
    min_foot_height_m: float
    nlp_variables: int
    iterations: int
    wall_s: float
    states: list[list[float]] = field(default_factory=list)
    """x at every collocation node, phase after phase (impacts between phases)."""
    times: list[float] = field(default_factory=list)


def solve_multistage(setup: str = "fixed_order", steps: int = 4, intervals: int = 10, degree: int = 3,
                     weight: float = 0.5, tol: float = 1e-6) -> MultiStageResult:
    """Solve one set-up; ``weight`` is (A.13)'s γ (only for ``appendix_a2``)."""
    if setup not in ("fixed_order", "appendix_a2"):
        raise ValueError(f"setup: expected fixed_order or appendix_a2, got {setup!r}")
    if setup == "appendix_a2":
        steps = 2
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps: need a positive integer, got {steps!r}")
    if not isinstance(intervals, int) or intervals < 1:
        raise ValueError(f"intervals: need a positive integer, got {intervals!r}")
    if not 0 <= weight <= 1:
        raise ValueError(f"weight: (A.13)'s γ must lie in [0, 1], got {weight!r}")
    t0 = time.perf_counter()
    p = WalkerParameters(M=1.0, m=1.0, leg=1.0)
    dyn, sw = build(p), walker_problem()
    D, tau = differentiation_matrix(degree), radau_points(degree)
    nx, L = 2 * NQ, p.leg
    w, lbw, ubw, w0, g, lbg, ubg = [], [], [], [], [], [], []
    distance = 2.0 if setup == "fixed_order" else 1.2
    T_guess = 5.4 if setup == "fixed_order" else 2.0

    def var(name: str, n: int, lo: float | np.ndarray, hi: float | np.ndarray, guess: np.ndarray | list[float]
            ) -> ca.MX:
        v = ca.MX.sym(name, n)
        w.append(v)
        lbw.append(np.broadcast_to(lo, (n,)).astype(float))
        ubw.append(np.broadcast_to(hi, (n,)).astype(float))
        w0.append(np.asarray(guess, dtype=float).ravel())
        return v

    def add(expr: ca.MX, lo: float | np.ndarray, hi: float | np.ndarray) -> None:
        g.append(expr)
        lbg.append(np.broadcast_to(lo, (expr.numel(),)).astype(float))
        ubg.append(np.broadcast_to(hi, (expr.numel(),)).astype(float))

    def foot_velocity(x: ca.MX, j: int) -> ca.MX:
        return ca.vertcat(x[4] - L * ca.cos(x[2 + j]) * x[6 + j], x[5] + L * ca.sin(x[2 + j]) * x[6 + j])

    weights = _radau_weights(degree)
    effort = ca.MX(0)  # what 0 + e would convert 0 to
    Ts: list[ca.MX] = []
    nodes: list[tuple[int, int, ca.MX]] = []
    x_start: ca.MX | None = None
    first: ca.MX | None = None
    for k in range(steps):
        j = k % 2  # stance foot: 0 left (mode 1), 1 right (mode 2)
        Tk = var(f"T{k}", 1, 0.05, 20.0, [T_guess / steps])
        Ts.append(Tk)
        s_of = lambda i, t, k=k: (k + (i + t) / intervals) / steps  # noqa: E731 — guess's normalised time
        X = [var(f"X{k}_{i}", nx * (degree + 1), -1e3, 1e3,
                 np.concatenate([kinematic_walk(s_of(i, t), steps, distance, T_guess) for t in (0.0, *tau)]))
             for i in range(intervals)]
        U = [var(f"U{k}_{i}", 4, -50.0, 50.0, np.zeros(4)) for i in range(intervals)]
        if x_start is None:  # the first phase (every phase sets x_start for the next)
            first = X[0][:nx]
            add(foot_velocity(X[0][:nx], j), 0.0, 0.0)  # (A.7) at T₀: the first stance foot at rest
        else:
            add(X[0][:nx] - x_start, 0.0, 0.0)  # the impact of the previous phase's end
        for i in range(intervals):
            Xi, Ui = ca.reshape(X[i], nx, degree + 1), ca.reshape(U[i], 2, 2)
            if i > 0:
                add(Xi[:, 0] - ca.reshape(X[i - 1], nx, degree + 1)[:, degree], 0.0, 0.0)
            for c in range(1, degree + 1):
                u = Ui[:, 0] + tau[c - 1] * (Ui[:, 1] - Ui[:, 0])
                dx = ca.mtimes(Xi, ca.DM(D[c - 1]))
                add(dx - Tk / intervals * dyn.ode[j](Xi[:, c], u), 0.0, 0.0)
            effort += Tk / intervals * sum(weights[c - 1] * ca.sumsqr(Ui[:, 0] + tau[c - 1] * (Ui[:, 1] - Ui[:, 0]))
                                           for c in range(1, degree + 1))
            add(sw.path(Xi[:, degree], Ui[:, 1]), 0.0, np.inf)  # (7.6) / A.2's path constraints
            nodes.append((k, i, Xi))
        x_end = ca.reshape(X[-1], nx, degree + 1)[:, degree]
        feet = dyn.feet(x_end)
        last = k == steps - 1
        if not last or setup == "appendix_a2":
            other = 1 - j
            add(feet[2 * other + 1], 0.0, 0.0)  # (A.9)/(A.10): the swing foot on the ground …
            add(foot_velocity(x_end, other)[1], -np.inf, 0.0)  # … coming from above
            x_start = dyn.impact[other](x_end)  # (4.7) into the other mode
        else:
            x_start = x_end
    assert first is not None and x_start is not None  # steps ≥ 1
    x0 = first
    t_f = sum(Ts, ca.MX(0))  # what sum(Ts) starts from
    if setup == "fixed_order":
        r, lb, ub = sw.boundary(x0, x_start)  # (7.3)–(7.5)
        add(r, lb, ub)
        J = effort + t_f + (steps - 1)  # (7.9) with the |S| = steps − 1 of the fixed order
    else:
        f0 = dyn.feet(x0)
        add(ca.vertcat(x0[0], f0[1], f0[3]), 0.0, 0.0)  # (A.5a)
        add(f0[0] - f0[2], 0.2 * L, 0.8 * L)  # (A.5b)
        add(x0[2:4], -math.pi, math.pi)  # (A.5c)
        add(x0[4:8], -5 * L, 5 * L)  # (A.5d)
        add(x_start[0], L, np.inf)  # x_end = l ≤ x_h(T₂)
        add(ca.vertcat(x_start[2:4] - x0[2:4], x_start[4:8] - x0[4:8]), 0.0, 0.0)  # (A.11), (A.12)
        J = weight * t_f + (1 - weight) * effort  # (A.13)
    nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g)}
    solver = ca.nlpsol("multistage", "ipopt", nlp, {
        "expand": True, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": tol,
        "ipopt.max_iter": 3000, "ipopt.mu_strategy": "adaptive"})
    res = solver(x0=np.concatenate(w0), lbx=np.concatenate(lbw), ubx=np.concatenate(ubw),
                 lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    st = solver.stats()
    sol = np.asarray(res["x"]).ravel()
    out = ca.Function("out", [nlp["x"]], [ca.vertcat(*Ts), effort, x0, x_start,
                                          ca.horzcat(*[Xi for _, _, Xi in nodes])])
    Tv, eff, xa, xb, Xall = (np.asarray(v) for v in out(sol))
    eff = eff.item()
    Tv, Xall = Tv.ravel(), Xall.T  # rows: nodes
    feet_at = np.array([np.asarray(dyn.feet(x)).ravel() for x in Xall])
    cyc = np.concatenate([xa.ravel()[2:4] - xb.ravel()[2:4], xa.ravel()[4:8] - xb.ravel()[4:8]])
    times = [float(sum(Tv[:k]) + Tv[k] * (i + t) / intervals) for k, i, _ in nodes for t in (0.0, *tau)]
    ok = bool(st["success"])
    seq = [k % 2 + 1 for k in range(steps)]
    return MultiStageResult(
        status="success" if ok else "failed", reason="" if ok else f"IPOPT: {st['return_status']}",
        setup=setup, steps=steps, switches=steps - 1, mode_sequence=seq, phase_durations=Tv.tolist(),
        t_f=float(Tv.sum()), effort=float(eff), objective=float(res["f"]),
        objective_7_9=float(eff) + float(Tv.sum()) + steps - 1, x_h_end_m=float(xb.ravel()[0]),
        cyclicity_max_abs=float(np.max(np.abs(cyc))), min_foot_height_m=float(np.min(feet_at[:, [1, 3]])),
        nlp_variables=int(nlp["x"].numel()), iterations=int(st["iter_count"]), wall_s=time.perf_counter() - t0,
        states=Xall.tolist(), times=times,
    )


def _radau_weights(degree: int) -> np.ndarray:
    """Quadrature weights of the Radau points on [0, 1]: ∫ ℓ_c for the collocation polynomials."""
    nodes = np.array(radau_points(degree))
    V = np.vander(nodes, degree, increasing=True).T
    return np.linalg.solve(V, 1.0 / np.arange(1, degree + 1))
