"""The collocation NLP of a switched OCP on one grid (Sections 5.3.2 and 5.5), with γ a parameter.

Per interval i: states on flipped Radau points (degree d), controls linear (5.18), relaxed modes
a^i (5.7), ẋ = T Σ_j a^i_j f_j(x, u) (7.10), the vanishing constraints |a^i_j c_j(x^i_0)| ≤ γ
(5.19a), (5.21), Σ_j a^i_j = 1, the path constraints at the interval's end. Per inner grid point:
the relaxed indicator θ (5.10)/(5.12)/(5.14) and the aggregated jump x^{i+1}_0 = Δ(x^i_d; θ) (5.5).
An interval and a grid point are one CasADi function each, built once per problem and mapped
over the grid, so a new grid costs a map, not a new graph.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..transcription.multiple_shooting import Options
from ..transcription.radau import differentiation_matrix, radau_points
from .derivatives import Placed, block, hessian, jacobian
from .indicators import aggregated_jump, min_terms, relaxation
from .problem import Discretisation, HomotopyOptions, SwitchedProblem


class Blocks:
    """The interval and the grid-point functions of one problem (built once)."""

    def __init__(self, prob: SwitchedProblem, opts: HomotopyOptions) -> None:
        d, n, nx, nu = opts.degree, prob.n_modes, prob.nx, prob.nu
        D, tau = differentiation_matrix(d), radau_points(d)
        Xv, Zv, Uv = ca.SX.sym("X", nx * (d + 1)), ca.SX.sym("Z", d + 1), ca.SX.sym("U", 2 * nu)
        a, h, T, gamma = ca.SX.sym("a", n), ca.SX.sym("h"), ca.SX.sym("T"), ca.SX.sym("gamma")
        X, U = ca.reshape(Xv, nx, d + 1), ca.reshape(Uv, nu, 2)
        g: list[ca.SX] = []
        bounds: list[tuple[np.ndarray, np.ndarray]] = []

        def add(expr: ca.SX, lo: float, hi: float) -> None:
            g.append(ca.vec(expr))
            bounds.append((np.full(expr.numel(), lo), np.full(expr.numel(), hi)))

        for k in range(1, d + 1):
            u = U[:, 0] + tau[k - 1] * (U[:, 1] - U[:, 0])
            rhs = sum(a[j] * prob.dynamics[j](X[:, k], u) for j in range(n))  # (5.7) convexified
            add(ca.mtimes(X, ca.DM(D[k - 1])) - h * T * rhs, 0.0, 0.0)  # (7.10) collocation, time-transformed
            add(ca.dot(Zv, ca.DM(D[k - 1])) - h * T * prob.lagrange(X[:, k], u), 0.0, 0.0)  # ż₁ = T·L
        vc = ca.vertcat(*[a[j] * prob.mode_constraints[j](X[:, 0]) for j in range(n)])  # (5.19a)
        add(vc - gamma, -np.inf, 0.0)  # (5.21)
        add(-vc - gamma, -np.inf, 0.0)
        add(ca.sum1(a) - 1, 0.0, 0.0)  # a ∈ conv(Sⁿ)
        add(prob.path(X[:, d], U[:, 1]), 0.0, np.inf)  # at every grid point after t = 0
        penalty = h * T * ca.sum1(a * (1 - a))  # (5.23) per interval, without π₂
        self.interval = ca.Function("interval", [Xv, Zv, Uv, a, h, T, gamma], [ca.vertcat(*g), penalty])
        self.interval_bounds = tuple(np.concatenate(b) for b in zip(*bounds, strict=True))

        am, an = ca.MX.sym("a", n), ca.MX.sym("a_next", n)
        r = relaxation(prob.indicators, n, am, an)
        x_end, x_next = ca.MX.sym("x_end", nx), ca.MX.sym("x_next", nx)
        z_end, z_next = ca.MX.sym("z_end"), ca.MX.sym("z_next")
        t_end, t_next = ca.MX.sym("T"), ca.MX.sym("T_next")
        jump = x_next - aggregated_jump(prob.indicators, n, prob.jumps, x_end, r.theta)  # (5.5)
        parts = [r.g, jump, z_next - z_end, t_next - t_end]  # z₁, z₂ = T continuous: no jump
        lo = [np.zeros(r.g.numel()), np.zeros(nx), np.zeros(2)]
        hi = [np.full(r.g.numel(), np.inf), np.zeros(nx), np.zeros(2)]
        if opts.theta_upper_bounds:
            parts.append(r.upper)
            lo.append(np.zeros(r.upper.numel()))
            hi.append(np.full(r.upper.numel(), np.inf))
        self.n_theta = r.theta.numel()
        self.point = ca.Function("grid_point", [x_end, z_end, t_end, am, an, r.theta, r.beta,
                                                x_next, z_next, t_next],
                                 [ca.vertcat(*parts), r.cost]).expand()
        self.point_bounds = (np.concatenate(lo), np.concatenate(hi))
        a_last = ca.SX.sym("a", n)
        x_last = ca.SX.sym("x", nx)
        vc_last = ca.vertcat(*[a_last[j] * prob.mode_constraints[j](x_last) for j in range(n)])  # (5.19b)
        self.last = ca.Function("last_point", [x_last, a_last, gamma], [ca.vertcat(vc_last - gamma, -vc_last - gamma)])
        self.n_vc = vc_last.numel()
        self.d_interval = block(self.interval, [0, 1, 2, 3, 5], opts.integrality_penalty)  # (h, γ) parameters
        self.d_point = block(self.point, list(range(10)), prob.switch_cost)


def blocks(prob: SwitchedProblem, opts: HomotopyOptions) -> Blocks:
    """The problem's functions, built once for the life of ``prob`` per set of what they depend on
    (the Hessian blocks carry π and π₂ as the weights of their costs)."""
    cache = prob.__dict__.setdefault("_blocks", {})
    key = (opts.degree, opts.theta_upper_bounds, opts.integrality_penalty, prob.switch_cost)
    if key not in cache:
        cache[key] = Blocks(prob, opts)
    return cache[key]


class SwitchedNLP:
    """The NLP of one grid h (fractions of [0, 1]); γ is its parameter."""

    def __init__(self, prob: SwitchedProblem, h: np.ndarray, opts: HomotopyOptions) -> None:
        t0 = time.perf_counter()
        self.prob, self.h, self.opts = prob, np.asarray(h, dtype=float), opts
        b = blocks(prob, opts)
        d, N, n, nx, nu, m = opts.degree, len(h), prob.n_modes, prob.nx, prob.nu, b.n_theta
        if N < 2:
            raise ValueError(f"h: a switched grid needs at least two intervals, got {N}")
        gamma = ca.MX.sym("gamma")
        X, Z = ca.MX.sym("X", nx * (d + 1), N), ca.MX.sym("Z", d + 1, N)
        U, A = ca.MX.sym("U", 2 * nu, N), ca.MX.sym("A", n, N)
        TH, BE = ca.MX.sym("theta", m, N - 1), ca.MX.sym("beta", m, N - 1)
        T = ca.MX.sym("T", 1, N)  # z₂ per interval (Section 7.1.5), so no column couples all of them
        hrow = ca.DM(self.h).T
        z_int = ca.vertcat(X, Z, U, A, T)
        g_int, pen = b.interval.map(N, "serial")(X, Z, U, A, hrow, T, gamma)
        z_pt = ca.vertcat(X[nx * d:, :N - 1], Z[d, :N - 1], T[:, :N - 1], A[:, :N - 1], A[:, 1:], TH, BE,
                          X[:nx, 1:], Z[0, 1:], T[:, 1:])
        g_pt, cost = b.point.map(N - 1, "serial")(*ca.vertsplit(z_pt, np.cumsum(
            [0, nx, 1, 1, n, n, m, m, nx, 1, 1]).tolist()))
        r_b, lb_b, ub_b = prob.boundary(X[:nx, 0], X[nx * d:, N - 1])
        g_rest = ca.vertcat(r_b, Z[0, 0], b.last(X[nx * d:, N - 1], A[:, N - 1], gamma))
        self.lbg = np.concatenate([np.tile(b.interval_bounds[0], N), np.tile(b.point_bounds[0], N - 1),
                                   np.broadcast_to(lb_b, (r_b.numel(),)), [0.0], np.full(2 * b.n_vc, -np.inf)])
        self.ubg = np.concatenate([np.tile(b.interval_bounds[1], N), np.tile(b.point_bounds[1], N - 1),
                                   np.broadcast_to(ub_b, (r_b.numel(),)), [0.0], np.zeros(2 * b.n_vc)])
        # (7.12) with the relaxed switching costs π·Σθ, and (5.23) if π₂ > 0
        J = Z[d, N - 1] + T[N - 1] + prob.switch_cost * ca.sum2(cost)
        if opts.integrality_penalty > 0:
            J += opts.integrality_penalty * ca.sum2(pen)
        w = ca.vertcat(ca.vec(X), ca.vec(Z), ca.vec(U), ca.vec(A), ca.vec(TH), ca.vec(BE), ca.vec(T))
        self.N, self.d, self.n_theta = N, d, m
        self.sizes = [nx * (d + 1) * N, (d + 1) * N, 2 * nu * N, n * N, m * (N - 1), m * (N - 1), N]
        off = self._offsets()
        k, k1 = np.arange(N)[:, None], np.arange(N - 1)[:, None]
        sx = nx * (d + 1)
        cols_int = np.hstack([off[0] + sx * k + np.arange(sx), off[1] + (d + 1) * k + np.arange(d + 1),
                              off[2] + 2 * nu * k + np.arange(2 * nu), off[3] + n * k + np.arange(n), off[6] + k])
        cols_pt = np.hstack([off[0] + sx * k1 + nx * d + np.arange(nx), off[1] + (d + 1) * k1 + d, off[6] + k1,
                             off[3] + n * k1 + np.arange(n), off[3] + n * (k1 + 1) + np.arange(n),
                             off[4] + m * k1 + np.arange(m), off[5] + m * k1 + np.arange(m),
                             off[0] + sx * (k1 + 1) + np.arange(nx), off[1] + (d + 1) * (k1 + 1), off[6] + k1 + 1])
        mi, mp = b.interval_bounds[0].size, b.point_bounds[0].size
        places = [Placed(b.d_interval, z_int, [hrow, gamma], np.arange(N * mi).reshape(N, mi), cols_int),
                  Placed(b.d_point, z_pt, [], N * mi + np.arange((N - 1) * mp).reshape(N - 1, mp), cols_pt)]
        jac_g = jacobian(w.numel(), w, gamma, places, g_rest)
        g = ca.vertcat(ca.vec(g_int), ca.vec(g_pt), g_rest)  # the rows' order of jac_g
        lam_rest, sigma = ca.MX.sym("lam_rest", g_rest.numel()), ca.MX.sym("sigma")
        hess_l = hessian(w.numel(), w, gamma, places,
                         (lam_rest, sigma, ca.dot(lam_rest, g_rest) + sigma * (Z[d, N - 1] + T[N - 1])))
        xl, xu = prob.x_bounds
        self.lbw = np.concatenate([np.tile(xl, (d + 1) * N), np.full((d + 1) * N, -np.inf),
                                   np.tile(prob.u_bounds[0], 2 * N), np.zeros(n * N), np.zeros(2 * m * (N - 1)),
                                   np.full(N, prob.T_bounds[0])])
        self.ubw = np.concatenate([np.tile(xu, (d + 1) * N), np.full((d + 1) * N, np.inf),
                                   np.tile(prob.u_bounds[1], 2 * N), np.ones(n * N), np.ones(2 * m * (N - 1)),
                                   np.full(N, prob.T_bounds[1])])
        self.nlp = {"x": w, "p": gamma, "f": J, "g": g}
        self.derivatives = {"hess_lag": hess_l, "jac_g": jac_g}
        # IPOPT's defaults but tol (Section 7.1.6), and two choices measured on the walker: METIS
        # ordering halved MUMPS's time per iteration (the KKT matrix is banded), and the adaptive
        # barrier update needed far fewer iterations per NLP than the monotone one, to the same
        # solution (benchmarks/switched_walker.py).
        self._options: Options = {**self.derivatives, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                         "ipopt.tol": opts.tol, "ipopt.max_iter": opts.max_iter, "ipopt.mumps_pivot_order": 5}
        self.solver = ca.nlpsol("switched", "ipopt", self.nlp, {**self._options, "ipopt.mu_strategy": "adaptive"})
        self._monotone: ca.Function | None = None
        self.build_s = time.perf_counter() - t0

    @property
    def monotone(self) -> ca.Function:
        """The same NLP with IPOPT's default (monotone) barrier update: the fallback when the
        adaptive one fails in its step computation (the subsequent indicators at γ ≈ 4e-5)."""
        if self._monotone is None:
            self._monotone = ca.nlpsol("switched_monotone", "ipopt", self.nlp, self._options)
        return self._monotone

    def _offsets(self) -> np.ndarray:
        return np.cumsum([0, *self.sizes])

    def fixed_modes(self, s: Discretisation, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds that hold the modes and indicators at the guess's: a fixed-sequence problem."""
        lbw, ubw = self.lbw.copy(), self.ubw.copy()
        off = self._offsets()
        lbw[off[3]:off[4]] = ubw[off[3]:off[4]] = s.A.ravel()
        lbw[off[4]:off[5]] = ubw[off[4]:off[5]] = theta.ravel()
        return lbw, ubw

    def pack(self, s: Discretisation, theta: np.ndarray, beta: np.ndarray) -> np.ndarray:
        return np.concatenate([s.X.ravel(), s.Z.ravel(), s.U.ravel(), s.A.ravel(), theta.ravel(), beta.ravel(),
                               np.full(self.N, s.T)])

    def unpack(self, w: np.ndarray) -> tuple[Discretisation, np.ndarray, np.ndarray]:
        prob, N, d, m = self.prob, self.N, self.d, self.n_theta
        off = self._offsets()
        X = w[off[0]:off[1]].reshape(N, d + 1, prob.nx)
        Z = w[off[1]:off[2]].reshape(N, d + 1)
        U = w[off[2]:off[3]].reshape(N, 2, prob.nu)
        A = w[off[3]:off[4]].reshape(N, prob.n_modes)
        th = w[off[4]:off[5]].reshape(N - 1, m)
        be = w[off[5]:off[6]].reshape(N - 1, m)
        return Discretisation(self.h, X, Z, U, A, float(w[off[6]:off[7]][-1])), th, be


def initial_indicators(prob: SwitchedProblem, A: np.ndarray, n_theta: int) -> tuple[np.ndarray, np.ndarray]:
    """θ = the indicator's minimum between a^i and a^{i+1} (Section 7.1.5's warm start), β picking
    the smaller term, so that (5.10)/(5.12)/(5.14) hold with equality."""
    terms = [min_terms(prob.indicators, prob.n_modes, A[i], A[i + 1]) for i in range(len(A) - 1)]
    first = np.array([np.asarray(f, dtype=float).ravel() for f, _ in terms]).reshape(-1, n_theta)
    second = np.array([np.asarray(c, dtype=float).ravel() for _, c in terms]).reshape(-1, n_theta)
    return np.minimum(first, second), (first <= second).astype(float)
