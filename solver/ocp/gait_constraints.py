"""The constraints (7.17)–(7.30) and the objective (7.31) of (7.32) for one parameter value.

Shared by the gait OCP (one scenario) and the classical robust OCP (6.7) (one per scenario,
controls and durations shared): both call ``add_gait_constraints`` with their own variables.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..dynamics.multibody import WalkerDynamics
from ..dynamics.planar_chain import par
from ..model.patient import JOINTS, PatientModel
from ..model.state import JOINT_Q, NQ, Q, qdot
from ..transcription.multiple_shooting import effort_interval

# Indices in the feet vector (x_l, y_l, x_r, y_r, ẋ_l, ẏ_l, ẋ_r, ẏ_r).
FXL, FYL, FXR, FYR, FVXL, FVYL, FVXR, FVYR = range(8)
SWING_Y = (FYL, FYR)
"""Height of the swing foot in phase 1 (left) and phase 2 (right)."""
CYCLIC_POSTURE = [Q.YP, Q.PHI_P, Q.HIP_L, Q.HIP_R]
"""The entries of x that (7.27) makes periodic."""
CYCLIC_VELOCITIES = [qdot(i) for i in (Q.XP, Q.YP, Q.PHI_P, Q.HIP_L, Q.KNEE_L)]
"""The entries of x that (7.28) makes periodic (after the impact x(T2⁺))."""

class Constraints:
    """g(w) with bounds, each block labelled by the equation it implements."""

    def __init__(self) -> None:
        self.g: list[ca.MX] = []
        self.lb: list[np.ndarray] = []
        self.ub: list[np.ndarray] = []
        self.labels: list[str] = []

    def add(self, label: str, expr: ca.MX, lb: float, ub: float) -> None:
        expr = ca.vec(expr)
        n = expr.numel()
        self.g.append(expr)
        self.lb.append(np.full(n, lb))
        self.ub.append(np.full(n, ub))
        self.labels += [label] * n

    def eq(self, label: str, expr: ca.MX) -> None:
        self.add(label, expr, 0.0, 0.0)

    def geq(self, label: str, expr: ca.MX) -> None:
        self.add(label, expr, 0.0, np.inf)

    def extend(self, other: Constraints) -> None:
        """Append ``other``'s blocks after these."""
        self.g += other.g
        self.lb += other.lb
        self.ub += other.ub
        self.labels += other.labels


SIMPLE_BOUNDS = "(7.29), (7.30), (7.32b–c) bounds on states, controls and durations"


def violation(value: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """How far each entry of ``value`` lies outside [lb, ub] (0 inside)."""
    return np.maximum(np.maximum(lb - value, 0.0), np.maximum(value - ub, 0.0))


def worst_violation(labels: list[str], g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray,
                    w: np.ndarray, lbw: np.ndarray, ubw: np.ndarray) -> tuple[str, float]:
    """The equation whose constraint (or a simple bound) is violated most at (w, g), and by how much."""
    vg, vw = violation(g, lbg, ubg), violation(w, lbw, ubw)
    ig, iw = int(np.argmax(vg)) if vg.size else 0, int(np.argmax(vw)) if vw.size else 0
    best_g = float(vg[ig]) if vg.size else 0.0
    best_w = float(vw[iw]) if vw.size else 0.0
    return (labels[ig], best_g) if best_g >= best_w else (SIMPLE_BOUNDS, best_w)


def add_gait_constraints(
    c: Constraints,
    model: PatientModel,
    dyn: WalkerDynamics,
    F: list[ca.Function],
    grf: list[ca.Function],
    X: list[ca.MX],
    U: list[ca.MX],
    H: ca.MX,
    b: ca.MX,
    N: int,
) -> tuple[ca.MX, ca.MX, ca.MX]:
    """Add (7.17)–(7.28) and (7.32e–f) for node states X, controls U, durations H and the patient
    vector θ = ``b`` to ``c``; return the objective (7.31), the effort term and x(T2⁺). F[j] is
    phase j's shooting interval mapped over the N intervals, grf[j] its ground reaction mapped
    over the N+1 nodes. ``model`` gives the topology only (which joints are passive)."""
    m = model
    mu = par(b, "friction")
    effort = ca.MX(0)  # what 0 + e would convert 0 to
    for j in range(2):
        h = H[j] / N
        # (7.32e) dynamics: continuity of the multiple-shooting nodes.
        xf, swing_y = F[j](X[j][:, :-1], U[j][:, :-1], U[j][:, 1:], h, b)
        c.eq("(7.32e) continuity", xf - X[j][:, 1:])
        lam = grf[j](X[j], U[j], b)
        tag = ("7.20", "7.21", "7.22") if j == 0 else ("7.24a", "7.24b", "7.24c")
        c.geq(f"({tag[0]}) vertical ground reaction", lam[1, :])
        c.geq(f"({tag[1]}) friction cone", mu * lam[1, :] - lam[0, :])
        c.geq(f"({tag[1]}) friction cone", mu * lam[1, :] + lam[0, :])
        # The swing foot stays above the ground at every RK4 substep, not only at the nodes;
        # the last point is the landing, an equality (7.23a)/(7.25a).
        c.geq(f"({tag[2]}) swing foot above ground", swing_y[:-1])
        effort = effort + ca.sum2(effort_interval(U[j][:, :-1], U[j][:, 1:], h))

    x0, x1m = X[0][:, 0], X[0][:, -1]
    x2p, x2m = X[1][:, 0], X[1][:, -1]
    f0, f1, f2 = dyn.feet(x0, b), dyn.feet(x1m, b), dyn.feet(x2m, b)
    c.eq("(7.17a) both feet on the ground at t=0", ca.vertcat(f0[FYL], f0[FYR]))
    c.eq("(7.17b) right foot at rest at t=0", ca.vertcat(f0[FVXR], f0[FVYR]))
    c.geq("(7.18b) left foot behind right foot", f0[FXR] - f0[FXL])
    eps = ca.log(par(b, "eps_pass"))
    for name in JOINTS:
        if m.joint(name).passive:
            qi = x0[JOINT_Q[name]]
            lo, hi = par(b, f"{name}_lower"), par(b, f"{name}_upper")
            c.geq("(7.19) initial passive forces below eps_pass", qi - (lo - eps / par(b, f"{name}_c_lower")))
            c.geq("(7.19) initial passive forces below eps_pass", (hi + eps / par(b, f"{name}_c_upper")) - qi)
    c.eq("(7.23a) left foot lands at T1", f1[FYL])
    c.add("(7.23b) left foot moves down at T1", f1[FVYL], -np.inf, 0.0)
    c.eq("(7.32f) impact map Δ1 at T1", x2p - dyn.phases[1].impact(x1m, b))
    c.eq("(7.25a) right foot lands at T2", f2[FYR])
    c.add("(7.25b) right foot moves down at T2", f2[FVYR], -np.inf, 0.0)
    xend = dyn.phases[0].impact(x2m, b)
    c.geq("(7.26) walk forward", x2m[Q.XP] - par(b, "x_end"))
    c.eq("(7.27) cyclic posture", x0[CYCLIC_POSTURE] - x2m[CYCLIC_POSTURE])
    c.eq("(7.28) cyclic velocities", x0[CYCLIC_VELOCITIES] - xend[CYCLIC_VELOCITIES])

    # (7.31) objective: duration weight · T2 + ∫ Σ u² dt.
    T2 = H[0] + H[1]
    J = par(b, "duration_weight") * T2 + effort
    return J, effort, xend


def state_bounds(model: PatientModel) -> tuple[np.ndarray, np.ndarray]:
    """(7.29) angles and (7.30) velocities within their bounds; the position is free."""
    lb = np.array([-np.inf] * Q.PHI_P + [-model.gait.angle_bound] * (NQ - Q.PHI_P) + [-model.gait.velocity_bound] * NQ)
    return lb, -lb
