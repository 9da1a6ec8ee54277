"""The classical robust counterpart (6.7), (6.10) of the gait OCP (7.32), as a multi-scenario OCP.

The patient cannot adapt to the realised p: one control u(·) and one pair of phase durations
serve every scenario p_s; each scenario has its own states and must satisfy every constraint of
(7.32) with its own bounds b(p_s) (6.1b). The initial state is x0(u, p) of (6.6c): by default
the state of the cyclic gait (7.27)–(7.28) that the shared control produces for that p, so it
differs between scenarios; ``shared_initial_state`` makes it one controllable parameter instead
(much harder: on Ω_p = [9°, 11°]² IPOPT did not finish in 10 minutes).
The objective (7.31) depends only on u and T2, so min_u max_s φ_s is φ of the shared choice.
Scenarios: the vertices of Ω_p, plus optional interior samples.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..dynamics.multibody import NTHETA
from ..model.parameters import to_units
from ..model.state import Q
from ..transcription.multiple_shooting import Options
from .compiled_cache import jit_scratch, load_or_build, structure_key
from .gait_constraints import Constraints, add_gait_constraints, state_bounds, worst_violation
from .gait_ocp import GaitOCP, OCPGraph
from .layout import ScenarioLayout
from .solution import GaitSolution

INFEASIBLE = ("Infeasible_Problem_Detected",)


@dataclass
class ClassicalResult:
    """A solution of (6.7) over the scenarios, or the report that none was found."""

    status: str
    """'success', 'infeasible' (IPOPT converged to a point of locally minimal infeasibility) or 'failed'."""
    reason: str
    scenarios_deg: list[list[float]]
    objective: float
    T1: float
    T2: float
    iterations: int
    wall_s: float
    max_constraint_violation: float
    w: list[float] = field(repr=False, default_factory=list)

    @property
    def feasible(self) -> bool | None:
        return True if self.status == "success" else (False if self.status == "infeasible" else None)


class ClassicalGaitOCP:
    """(6.7) for ``n_scenarios`` values of p, built once from a GaitOCP's compiled intervals."""

    def __init__(self, ocp: GaitOCP, n_scenarios: int, shared_initial_state: bool = False) -> None:
        if not isinstance(n_scenarios, int) or n_scenarios < 1:
            raise ValueError(f"scenarios: must be a positive integer, got {n_scenarios!r}")
        self.ocp, self.S = ocp, n_scenarios
        m, o, N, S = ocp.model, ocp.options, ocp.options.n_intervals, n_scenarios
        self.layout = L = ScenarioLayout(N, S)
        self.size = L.size
        w = ca.MX.sym("w", self.size)
        theta = ca.MX.sym("theta", NTHETA * S)
        B = ca.reshape(theta, NTHETA, S)
        H = w[L.h]
        U = [L.U(w, j) for j in range(2)]

        def transcribe(gr: OCPGraph) -> tuple[Constraints, ca.MX]:
            """(6.1b): every constraint of (7.32) for each scenario's θ, on ``gr``'s dynamics, one
            scenario's block after the other as the single OCP orders them; then (6.6c) if shared."""
            c, shared = Constraints(), Constraints()
            first: tuple[ca.MX, ca.MX] | None = None  # J and x(0) of the first scenario
            for s in range(S):
                X = [L.X(w, s, j) for j in range(2)]
                Js, _, _ = add_gait_constraints(c, m, gr.node_dyn, gr.F, gr.grf, X, U, H, B[:, s], N)
                if first is None:
                    first = Js, X[0][:, 0]
                elif shared_initial_state:
                    shared.eq("(6.6c) one initial state for every scenario", X[0][:, 0] - first[1])
            assert first is not None  # S ≥ 1
            c.extend(shared)
            return c, first[0]

        c, _ = transcribe(ocp.graph(False))
        self.n_shared_rows = sum(e.numel() for e in c.g) - S * len(ocp.lbg)
        lbw, ubw = np.full(self.size, -np.inf), np.full(self.size, np.inf)
        lbw[L.h], ubw[L.h] = o.min_phase_duration, o.max_phase_duration
        for j in range(2):
            lbw[L.u[j]], ubw[L.u[j]] = -1.0, 1.0
        xlb, xub = state_bounds(m)
        for s in range(S):
            lbw[L.states[s]] = np.tile(xlb, 2 * (N + 1))
            ubw[L.states[s]] = np.tile(xub, 2 * (N + 1))
            lbw[L.x[s][0].start + Q.XP] = ubw[L.x[s][0].start + Q.XP] = 0.0
        self.lbw, self.ubw = lbw, ubw
        self.lbg, self.ubg = np.concatenate(c.lb), np.concatenate(c.ub)
        self.g_labels = c.labels
        opts: Options = {**ocp.solver_options["cold"], "ipopt.max_wall_time": min(o.max_wall_s, 900.0)}
        self.shared_initial_state = shared_initial_state
        family = structure_key({"gait": ocp.family, "scenarios": S, "shared_x0": shared_initial_state,
                                "ipopt": opts, "derivatives": "scenario blocks" if o.block_derivatives else "casadi"})

        self.w_sym, self.theta_sym = w, theta
        self._transcribe = transcribe

        def build() -> ca.Function:
            J, g = self.nlp(o.compile)
            return ca.nlpsol("gait_classical", "ipopt", {"x": w, "p": theta, "f": J, "g": g},
                             {**opts, **self.derivatives(o.compile, g)})

        with jit_scratch():
            self._solver = load_or_build(family, "gait_classical", build)[0] if o.compile else build()

    def scenario_indices(self, s: int) -> np.ndarray:
        """Where each entry of the single OCP's w sits in this w, for scenario s."""
        one, L = self.ocp.layout, self.layout
        idx = np.zeros(one.size, dtype=int)
        idx[one.h] = np.arange(L.h.start, L.h.stop)
        for j in range(2):
            idx[one.u[j]] = np.arange(L.u[j].start, L.u[j].stop)
            idx[one.x[j]] = np.arange(L.x[s][j].start, L.x[s][j].stop)
        return idx

    def nlp(self, compile: bool) -> tuple[ca.MX, ca.MX]:
        """(J, g) of (6.7) on ``w_sym``, ``theta_sym`` (all scenarios' θ), on the compiled dynamics or not."""
        c, J = self._transcribe(self.ocp.graph(compile))
        return J, ca.vertcat(*c.g)

    def derivatives(self, compile: bool, g: ca.MX | None = None) -> dict[str, ca.Function]:
        """nlpsol's ``jac_g`` and ``hess_lag`` from the single OCP's (block_derivatives.py), one
        scenario at a time: g of (6.7) is the scenarios' g of (7.32), each in its own states and the
        shared controls and durations, then the (6.6c) rows, which are linear. The objective is the
        first scenario's (it depends on the shared variables only). Nothing new to compile. ``g``: the
        constraints of ``nlp(compile)``, if the caller has them already."""
        one = self.ocp.derivatives() if compile == self.ocp.options.compile else {}
        if not one:
            return {}
        w, theta = self.w_sym, self.theta_sym
        g = self.nlp(compile)[1] if g is None else g
        n, n1, S, nt = self.size, self.ocp.layout.size, self.S, NTHETA
        ng1 = len(self.ocp.lbg)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", len(self.lbg))
        gs, jacs, hess = [], [], ca.MX(n, n)
        for s in range(S):
            idx = self.scenario_indices(s)
            P = ca.DM.triplet(list(range(n1)), idx.tolist(), ca.DM.ones(n1), n1, n)
            ws, bs = w[idx.tolist()], theta[s * nt:(s + 1) * nt]
            gsc, jsc = one["jac_g"](ws, bs)
            gs.append(gsc)
            jacs.append(ca.mtimes(jsc, P))
            up = one["hess_lag"](ws, bs, lam_f if s == 0 else 0, lam_g[s * ng1:(s + 1) * ng1])
            full = up + up.T - ca.diag(ca.diag(up))
            hess += ca.mtimes([P.T, full, P])
        extra = g[S * ng1:]
        jac = ca.vertcat(*jacs, ca.jacobian(extra, w))
        return {
            "jac_g": ca.Function("nlp_jac_g", [w, theta], [ca.vertcat(*gs, extra), jac], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("nlp_hess_l", [w, theta, lam_f, lam_g], [ca.triu(hess)],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        }

    def guess_from(self, sol: GaitSolution) -> np.ndarray:
        """Shared durations and controls from ``sol``, its states for every scenario."""
        w, out = np.asarray(sol.w), np.zeros(self.layout.size)
        for s in range(self.S):
            out[self.scenario_indices(s)] = w
        return out

    def solve(self, scenarios: list[tuple[float, ...]], guess: GaitSolution) -> ClassicalResult:
        """(6.7) over ``scenarios`` (rad) from the gait ``guess`` (e.g. g at the worst vertex)."""
        if len(scenarios) != self.S:
            raise ValueError(f"scenarios: expected {self.S}, got {len(scenarios)}")
        for p in scenarios:
            self.ocp.check_p(p, "scenarios")
        B = np.column_stack([self.ocp.model.theta_for(p) for p in scenarios])
        t0 = time.perf_counter()
        try:
            res = self._solver(x0=self.guess_from(guess), p=B.T.ravel(), lbx=self.lbw, ubx=self.ubw,
                               lbg=self.lbg, ubg=self.ubg)
            st = self._solver.stats()
        except RuntimeError as e:
            return ClassicalResult("failed", f"solver error: {str(e).splitlines()[-1][:300]}",
                                   [to_units(self.ocp.model.parameters, p) for p in scenarios], math.nan, math.nan,
                                   math.nan, 0, time.perf_counter() - t0, math.inf)
        wall = time.perf_counter() - t0
        L = self.layout
        w, g = np.asarray(res["x"]).ravel(), np.asarray(res["g"]).ravel()
        where, viol = worst_violation(self.g_labels, g, self.lbg, self.ubg, w, self.lbw, self.ubw)
        ipopt = str(st.get("return_status"))
        if st.get("success") and ipopt == "Solve_Succeeded" and viol <= self.ocp.options.tol:
            status, reason = "success", ipopt
        elif ipopt in INFEASIBLE:
            status = "infeasible"
            reason = (f"{ipopt}: IPOPT converged to a point of locally minimal constraint violation "
                      f"({viol:.3g}); no single control found that walks for every scenario")
        else:
            status = "failed"
            reason = ipopt if viol <= self.ocp.options.tol else f"{ipopt} (violation {viol:.3g}, in {where})"
        return ClassicalResult(
            status=status, reason=reason, scenarios_deg=[to_units(self.ocp.model.parameters, p) for p in scenarios],
            objective=float(res["f"]), T1=float(w[L.h][0]), T2=float(w[L.h].sum()),
            iterations=int(st.get("iter_count", 0)),
            wall_s=wall, max_constraint_violation=viol, w=w.tolist(),
        )
