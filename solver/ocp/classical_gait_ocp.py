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
from typing import Any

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

    def summary(self) -> dict[str, Any]:
        ok = self.status == "success"
        return {
            "status": self.status, "reason": self.reason, "feasible": self.feasible,
            "scenarios_deg": self.scenarios_deg, "objective": self.objective if ok else None,
            "T1": self.T1 if ok else None, "T2": self.T2 if ok else None,
            "iterations": self.iterations, "wall_s": self.wall_s,
            "max_constraint_violation": self.max_constraint_violation,
        }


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
        B = ca.MX.sym("B", NTHETA, S)
        H = w[L.h]
        U = [L.U(w, j) for j in range(2)]

        def transcribe(gr: OCPGraph) -> tuple[Constraints, ca.MX]:
            """(6.1b): every constraint of (7.32) for each scenario's θ, on ``gr``'s dynamics."""
            c = Constraints()
            first: tuple[ca.MX, ca.MX] | None = None  # J and x(0) of the first scenario
            for s in range(S):
                X = [L.X(w, s, j) for j in range(2)]
                Js, _, _ = add_gait_constraints(c, m, gr.node_dyn, gr.F, gr.grf, X, U, H, B[:, s], N)
                if first is None:
                    first = Js, X[0][:, 0]
                elif shared_initial_state:
                    c.eq("(6.6c) one initial state for every scenario", X[0][:, 0] - first[1])
            assert first is not None  # S ≥ 1
            return c, first[0]

        c, _ = transcribe(ocp.graph(False))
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
                                "ipopt": opts})

        def build() -> ca.Function:
            cc, J = transcribe(ocp.graph(o.compile))
            return ca.nlpsol("gait_classical", "ipopt", {"x": w, "p": ca.vec(B), "f": J, "g": ca.vertcat(*cc.g)}, opts)

        with jit_scratch():
            self._solver = load_or_build(family, "gait_classical", build)[0] if o.compile else build()

    def guess_from(self, sol: GaitSolution) -> np.ndarray:
        """Shared durations and controls from ``sol``, its states for every scenario."""
        one, L = self.ocp.layout, self.layout
        w, out = np.asarray(sol.w), np.zeros(self.layout.size)
        out[L.h] = w[one.h]
        for j in range(2):
            out[L.u[j]] = w[one.u[j]]
            for s in range(self.S):
                out[L.x[s][j]] = w[one.x[j]]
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
