"""Exact sensitivities of the lower level's answer g(p) to p, from one solution of (7.32).

At a KKT point (w*, λ*) of min J(w, θ) s.t. g(w, θ) ∈ [lbg, ubg], w ∈ [lbw, ubw], θ = θ(p):

- the optimal value's gradient is the Lagrangian's partial derivative (parametric sensitivity,
  the envelope theorem): dφ*/dp = (∇_θ J + λ_gᵀ ∇_θ g) · dθ/dp;
- the solution's derivative dw*/dp solves the linearised primal-dual system at the solution:
  [H + A_Iᵀ Σ_g A_I + Σ_w, A_Eᵀ, Eᵀ; A_E, 0, 0; E, 0, 0] [dw; dλ; dν] =
  −[∇²_wθ L + A_Iᵀ Σ_g ∇_θ g_I; ∇_θ g_E; 0] dθ/dp, with H = ∇²_ww L, A_E the equality and A_I the
  inequality constraints' Jacobians, Σ = |λ|/slack the barrier curvature of each inequality and
  simple bound (large where active, vanishing where not), E the fixed variables. Any other
  function of the solution (an assessment, a clinical measure) has the derivative of its value
  along the linearised solution w* + dw*·δp.

The functions are built once per topology (and OCP options): the Hessian and Jacobian are the
IPOPT solver's own compiled ones, the mixed products are compiled and cached like them.
Where the active set changes near p the derivative is one-sided at best: ``Sensitivity.degenerate``
counts inequalities that are neither clearly active nor clearly inactive.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeGuard

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..model.parameters import THETA_INDEX, per_unit, to_units
from ..summaries import SensitivitySummary
from .compiled_cache import load_or_build
from .gait_ocp import GaitOCP
from .solution import GaitSolution

ACTIVE_RATIO = 0.1
"""An inequality (or simple bound) counts as active when Σ = |λ|/slack exceeds this: IPOPT's final
iterate keeps λ·slack ≈ μ on every inequality, so an active one has a large λ and a tiny slack,
an inactive one the reverse."""
WEAK_RATIO = 1e-3
"""Σ between this and ``ACTIVE_RATIO``: nearly active, where the active set may change with p."""
SENSITIVITY_ERRORS = (RuntimeError, ArithmeticError, np.linalg.LinAlgError)
"""What a sensitivity may raise from its numbers (a CasADi evaluation, a singular system): an
analysis's answer stands without it. A ValueError or TypeError is a bug and is not caught."""
LINEARISED_STEP = 1e-4
"""Step (in units of the solver's p) along the linearised solution for the derivative of any
function of it (central difference, exact for the linearisation up to rounding)."""
COMPILED = ("sens_dtheta_L", "sens_cross")
"""The products' names in the compiled cache (with ``compile``)."""


class _Functions:
    """∇_θ L·v, ∇²_ww L, ∇_w g, and the mixed products ∇²_wθ L·v, ∇_θ g·v of (7.32), per OCP.

    ∇²_ww L, ∇_w g and g are the IPOPT solver's own (compiled) ``nlp_hess_l``, ``nlp_jac_g`` and
    ``nlp_g``, the functions its last iterations were computed with; the others are products on
    the graph the solver was built from."""

    def __init__(self, ocp: GaitOCP) -> None:
        compile = ocp.options.compile
        w, b = ocp.w_sym, ocp.theta_sym
        built: dict[str, ca.Function] = {}

        def build(name: str) -> ca.Function:
            if not built:
                gr = ocp.graph(compile)
                g = ca.vertcat(*gr.c.g)
                lam = ca.MX.sym("lam_g", g.numel())
                v = ca.MX.sym("v", b.numel())
                lag = gr.J + ca.dot(lam, g)
                # Forward mode along v = a column of dθ/dp: a few directions, where reverse mode
                # through the maps took 5–10× longer for ∇_θ L.
                built["sens_dtheta_L"] = ca.Function("dtheta_L", [w, b, lam, v], [ca.jtimes(lag, b, v)])
                built["sens_cross"] = ca.Function("cross", [w, b, lam, v],
                                                  [ca.jtimes(ca.gradient(lag, w), b, v), ca.jtimes(g, b, v)])
            return built[name]

        def get(name: str) -> ca.Function:
            # On the compiled graph the products call the compiled dynamics' derivatives (about 10×
            # faster than the virtual machine, the same numbers); building them runs gcc, so they
            # are cached on disk beside the solvers.
            return load_or_build(ocp.family, name, lambda: build(name))[0] if compile else build(name)

        self.dtheta_L, self.cross = (get(name) for name in COMPILED)
        solver = ocp.nlp_solver("warm")
        self.g = solver.get_function("nlp_g")
        self._hess_triu = solver.get_function("nlp_hess_l")
        self._jac_g = solver.get_function("nlp_jac_g")

    def hess(self, w: np.ndarray, b: np.ndarray, lam: np.ndarray) -> sp.csc_matrix:
        """∇²_ww L (objective weight 1), sparse and symmetric."""
        # DM arguments and a sparse result: numpy arguments and a dense .full() cost as much as
        # the evaluation itself.
        upper = sp.csc_matrix(self._hess_triu(ca.DM(w), ca.DM(b), 1.0, ca.DM(lam)).sparse())
        return sp.csc_matrix(upper + sp.triu(upper, 1).T)

    def jac_g(self, w: np.ndarray, b: np.ndarray) -> sp.csr_matrix:
        return sp.csr_matrix(self._jac_g(ca.DM(w), ca.DM(b))[1].sparse())


_FUNCTIONS: dict[str, _Functions] = {}
"""By topology family: the functions take (w, θ, λ) as numbers, so every patient of a topology shares them."""


def functions(ocp: GaitOCP) -> _Functions:
    """The sensitivity functions of the OCP's topology, built on first use (a few seconds)."""
    if ocp.topology_family not in _FUNCTIONS:
        _FUNCTIONS[ocp.topology_family] = _Functions(ocp)
    return _FUNCTIONS[ocp.topology_family]


def theta_jacobian(ocp: GaitOCP) -> np.ndarray:
    """dθ/dp (NTHETA × len(p)): every OCP parameter is itself an entry of θ, so a selection
    matrix, exact at any p, also at the edge of a parameter's range."""
    T = np.zeros((len(THETA_INDEX), len(ocp.model.parameters)))
    for i, name in enumerate(ocp.model.parameters):
        T[THETA_INDEX[name], i] = 1.0
    return T


@dataclass
class Sensitivity:
    """Derivatives at one solution with respect to the intervention parameters p (solver units)."""

    p: list[float]
    objective: np.ndarray
    """dφ*/dp of the OCP objective (7.31), by the envelope theorem."""
    dw: np.ndarray
    """dw*/dp (len(w) × len(p)) from the KKT system on the active set."""
    active_constraints: int
    active_bounds: int
    degenerate: int
    """Constraints or bounds at their bound with a vanishing multiplier: the active set may change here."""
    residual: float
    """Relative residual of the KKT solve (large: the system was singular)."""

    def of(self, ocp: GaitOCP, sol: GaitSolution, value: Callable[[GaitSolution], float]) -> np.ndarray:
        """d value(g(p))/dp for any function of the solution, along the linearised solution."""
        return self.of_many(ocp, sol, lambda s: {"v": value(s)})["v"]

    def of_many(self, ocp: GaitOCP, sol: GaitSolution, values: Callable[[GaitSolution], dict[str, float]]
                ) -> dict[str, np.ndarray]:
        """The same for several functions computed together (name → d/dp)."""
        plus, minus = [], []
        for i in range(len(self.p)):
            dp = np.zeros(len(self.p))
            dp[i] = LINEARISED_STEP
            plus.append(values(linearised(ocp, sol, self, dp)))
            minus.append(values(linearised(ocp, sol, self, -dp)))
        names = plus[0].keys() if plus else []
        return {k: np.array([(a[k] - b[k]) / (2 * LINEARISED_STEP) for a, b in zip(plus, minus, strict=True)])
                for k in names}


def summarise(ocp: GaitOCP, sol: GaitSolution, measures: Callable[[GaitSolution], dict[str, float]] | None = None,
              phi: Callable[[GaitSolution], float] | None = None) -> SensitivitySummary:
    """name → {parameter → derivative per unit of the parameter (per degree for angles)}: the
    OCP objective and every measure of ``measures``; ``phi``, the analysis's assessment φ (None:
    the objective); and the KKT solve's diagnostics."""
    names = list(ocp.model.parameters)
    s = sensitivity(ocp, sol)
    out: dict[str, dict[str, float]] = {"objective": per_unit(names, s.objective)}
    phi_key = " φ"  # not a measure's name

    def values(x: GaitSolution) -> dict[str, float]:
        return (measures(x) if measures is not None else {}) | ({phi_key: phi(x)} if phi is not None else {})

    derivatives = s.of_many(ocp, sol, values) if measures is not None or phi is not None else {}
    d_phi = derivatives.pop(phi_key, s.objective)
    out |= {k: per_unit(names, d) for k, d in derivatives.items()}
    return {"p_deg": to_units(names, sol.p), "per_unit": out, "phi": per_unit(names, d_phi),
            "nearly_active": s.degenerate, "kkt_residual": s.residual}


def linearised(ocp: GaitOCP, sol: GaitSolution, s: Sensitivity, dp: np.ndarray) -> GaitSolution:
    """The first-order solution at p + dp: w* + dw*·dp (for derivatives, not a gait to report)."""
    p = np.asarray(sol.p, dtype=float) + dp
    w = np.asarray(sol.w) + s.dw @ dp
    # Not theta_for: p ± a small step may leave a parameter's range, where no gait is solved.
    b = np.asarray(sol.theta) + theta_jacobian(ocp) @ dp
    g = np.asarray(functions(ocp).g(w, b)).ravel()
    res: dict[str, Any] = {"x": w, "g": g, "lam_g": sol.lam_g, "lam_x": sol.lam_x}
    return ocp.solution_from(tuple(p), b, res)


def tangent(ocp: GaitOCP, sol: GaitSolution, p: list[float] | tuple[float, ...]) -> GaitSolution:
    """The tangent predictor of g(p) from the converged ``sol``: ``sol`` with its primal vector
    w* + dw*/dp·(p − p*) clipped to the simple bounds, its multipliers kept (a warm start, not a
    gait: the homotopy's corrector solves (7.32) from it)."""
    s = sensitivity(ocp, sol)
    w = np.asarray(sol.w) + s.dw @ (np.asarray(p, dtype=float) - np.asarray(sol.p))
    return dataclasses.replace(sol, w=np.clip(w, ocp.lbw, ocp.ubw).tolist())


def supports(ocp: Any) -> TypeGuard[GaitOCP]:
    """Whether the lower level offers these sensitivities (the gait OCP; not the rocket car)."""
    return isinstance(ocp, GaitOCP)


def objective_gradient(ocp: GaitOCP, sol: GaitSolution) -> np.ndarray:
    """dφ*/dp of the objective (7.31) at a converged solution: ∇_θ L · dθ/dp (envelope theorem)."""
    if not sol.success:
        raise ValueError("solution: sensitivities need a converged solution")
    f, T = functions(ocp), theta_jacobian(ocp)
    w, b, lam = np.asarray(sol.w), np.asarray(sol.theta), np.asarray(sol.lam_g)
    return np.array([float(f.dtheta_L(w, b, lam, T[:, i])) for i in range(T.shape[1])])


def sensitivity(ocp: GaitOCP, sol: GaitSolution) -> Sensitivity:
    """The sensitivities of a converged solution of ``ocp`` at its p: the objective's by the
    envelope theorem, the solution's from the primal-dual system at IPOPT's final point — every
    inequality with its barrier curvature Σ = |λ|/slack, as in sIPOPT (Pirnay, López-Negrete &
    Biegler 2012), so that the derivative is that of the solutions IPOPT returns."""
    objective = objective_gradient(ocp, sol)
    f = functions(ocp)
    w, b, lam = np.asarray(sol.w), np.asarray(sol.theta), np.asarray(sol.lam_g)
    lam_x = np.asarray(sol.lam_x)
    T = theta_jacobian(ocp)

    g = np.asarray(f.g(w, b)).ravel()
    eq, fixed = ocp.lbg == ocp.ubg, ocp.lbw == ocp.ubw
    slack_g = np.minimum(np.abs(g - ocp.lbg), np.abs(g - ocp.ubg))
    slack_w = np.minimum(np.abs(w - ocp.lbw), np.abs(w - ocp.ubw))
    sigma_g = np.where(eq, 0.0, np.abs(lam) / np.maximum(slack_g, 1e-300))
    sigma_w = np.where(fixed | ~np.isfinite(slack_w), 0.0, np.abs(lam_x) / np.maximum(slack_w, 1e-300))
    degenerate = int(np.sum(~eq & (sigma_g > WEAK_RATIO) & (sigma_g <= ACTIVE_RATIO))
                     + np.sum(~fixed & (sigma_w > WEAK_RATIO) & (sigma_w <= ACTIVE_RATIO)))

    H = f.hess(w, b, lam)
    A = f.jac_g(w, b)
    AI = A[np.flatnonzero(~eq)]
    # The barrier's curvature on every inequality, Σ = |λ|/slack (as IPOPT's primal-dual system at
    # its final μ): large where active, vanishing where not, and smooth in between.
    Hb = H + AI.T @ sp.diags(sigma_g[~eq]) @ AI + sp.diags(sigma_w)
    AE = A[np.flatnonzero(eq)]
    E = sp.eye(len(w), format="csr")[np.flatnonzero(fixed)]
    n, ma, me = len(w), AE.shape[0], E.shape[0]
    K = sp.bmat([[Hb, AE.T, E.T], [AE, None, None], [E, None, None]], format="csc")
    rhs = np.zeros((n + ma + me, T.shape[1]))
    for i in range(T.shape[1]):
        hw, gb = (np.asarray(v).ravel() for v in f.cross(w, b, lam, T[:, i]))
        rhs[:n, i] = -hw - AI.T @ (sigma_g[~eq] * gb[~eq])
        rhs[n:n + ma, i] = -gb[eq]
    try:
        z = spla.splu(K).solve(rhs)
    except RuntimeError:  # exactly singular: the least-squares solution, as before
        z = np.linalg.lstsq(K.toarray(), rhs, rcond=None)[0]
    residual = float(np.linalg.norm(K @ z - rhs) / max(float(np.linalg.norm(rhs)), 1e-300))
    active_g, active_w = sigma_g > ACTIVE_RATIO, sigma_w > ACTIVE_RATIO
    return Sensitivity(p=list(sol.p), objective=objective, dw=z[:n], active_constraints=int(np.sum(active_g)),
                       active_bounds=int(np.sum(active_w)), degenerate=degenerate, residual=residual)
