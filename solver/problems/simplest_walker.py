"""The simplest walker of Appendix A.1: head mass M, two foot masses m, massless legs of length l.

q = (x_h, y_h, φ_l, φ_r); mode 1: left foot on the ground, mode 2: right foot. Lagrange's
equations of the first kind (A.4) give H(q) q̈ + C(q, q̇) = τ + G_j(q)ᵀ λ with τ = (0, 0, τ₁, τ₂)
(A.3); with the contact G_j q̈ = γ_j this is the KKT system (4.6). A switch into mode j is the
inelastic impact (4.7) with the new contact G_j.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

G_ACC = 9.81
NQ = 4


@dataclass(frozen=True)
class WalkerParameters:
    """p̄ = (M, m, l) of (A.1); l is ``leg``."""

    M: float = 1.0
    m: float = 0.1
    leg: float = 1.0
    """l, the length of both legs."""
    g: float = G_ACC

    def __post_init__(self) -> None:
        for name in ("M", "m", "leg", "g"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a positive number, got {v!r}")


def mass_matrix(q: ca.SX, p: WalkerParameters) -> ca.SX:
    """H(q, p̄) of Appendix A.1."""
    M, m, L = p.M, p.m, p.leg
    fl, fr = q[2], q[3]
    return ca.vertcat(
        ca.horzcat(M + 2 * m, 0, -m * L * ca.cos(fl), -m * L * ca.cos(fr)),
        ca.horzcat(0, M + 2 * m, m * L * ca.sin(fl), m * L * ca.sin(fr)),
        ca.horzcat(-m * L * ca.cos(fl), m * L * ca.sin(fl), m * L**2, 0),
        ca.horzcat(-m * L * ca.cos(fr), m * L * ca.sin(fr), 0, m * L**2),
    )


def bias(q: ca.SX, qd: ca.SX, p: WalkerParameters) -> ca.SX:
    """C(q, q̇, p̄) of Appendix A.1 (centrifugal and gravity terms)."""
    M, m, L, g = p.M, p.m, p.leg, p.g
    fl, fr, dl, dr = q[2], q[3], qd[2], qd[3]
    return ca.vertcat(
        m * L * dl**2 * ca.sin(fl) + m * L * dr**2 * ca.sin(fr),
        m * L * dl**2 * ca.cos(fl) + m * L * dr**2 * ca.cos(fr) + (M + 2 * m) * g,
        m * g * L * ca.sin(fl),
        m * g * L * ca.sin(fr),
    )


def contact(mode: int, q: ca.SX, qd: ca.SX, p: WalkerParameters) -> tuple[ca.SX, ca.SX]:
    """(G_j, γ_j): the stance foot's contact Jacobian and −Ġ_j q̇; mode 1 left, mode 2 right."""
    if mode not in (1, 2):
        raise ValueError(f"mode: 1 (left foot fixed) or 2 (right foot fixed), got {mode!r}")
    i = 2 if mode == 1 else 3
    phi, dphi = q[i], qd[i]
    G = ca.SX.zeros(2, NQ)
    G[0, 0], G[1, 1] = 1, 1
    G[0, i] = -p.leg * ca.cos(phi)
    G[1, i] = p.leg * ca.sin(phi)
    gamma = ca.vertcat(-p.leg * dphi**2 * ca.sin(phi), -p.leg * dphi**2 * ca.cos(phi))
    return G, gamma


def foot_positions(q: ca.SX, p: WalkerParameters) -> ca.SX:
    """(x_l, y_l, x_r, y_r): x_j = x_h − l sin φ_j, y_j = y_h − l cos φ_j."""
    return ca.vertcat(q[0] - p.leg * ca.sin(q[2]), q[1] - p.leg * ca.cos(q[2]),
                      q[0] - p.leg * ca.sin(q[3]), q[1] - p.leg * ca.cos(q[3]))


def kkt(mode: int, q: ca.SX, p: WalkerParameters) -> ca.SX:
    """M_j = [[H, G_jᵀ], [G_j, 0]] whose inverse Appendix A.1 prints."""
    G, _ = contact(mode, q, ca.SX.zeros(NQ), p)
    return ca.vertcat(ca.horzcat(mass_matrix(q, p), G.T), ca.horzcat(G, ca.SX.zeros(2, 2)))


@dataclass(frozen=True)
class WalkerDynamics:
    ode: tuple[ca.Function, ca.Function]
    """(x, τ) → ẋ in mode 1 and 2, x = (q, q̇), (4.6)."""
    force: tuple[ca.Function, ca.Function]
    """(x, τ) → λ, the stance foot's constraint force."""
    impact: tuple[ca.Function, ca.Function]
    """x⁻ → x⁺ for a switch *into* mode 1 resp. 2 (4.7): the new stance foot stops."""
    energy: ca.Function
    feet: ca.Function


def build(p: WalkerParameters | None = None) -> WalkerDynamics:
    p = p or WalkerParameters()
    x = ca.SX.sym("x", 2 * NQ)
    tau = ca.SX.sym("tau", 2)
    q, qd = x[:NQ], x[NQ:]
    H, C = mass_matrix(q, p), bias(q, qd, p)
    gen = ca.vertcat(0, 0, tau)  # (A.3)
    odes, forces, impacts = [], [], []
    for mode in (1, 2):
        G, gamma = contact(mode, q, qd, p)
        K = ca.vertcat(ca.horzcat(H, G.T), ca.horzcat(G, ca.SX.zeros(2, 2)))
        sol = ca.solve(K, ca.vertcat(gen - C, gamma))  # (4.6) with λ on the right-hand side
        qdd, lam = sol[:NQ], -sol[NQ:]
        odes.append(ca.Function(f"walker_ode_{mode}", [x, tau], [ca.vertcat(qd, qdd)], ["x", "tau"], ["xdot"]))
        forces.append(ca.Function(f"walker_force_{mode}", [x, tau], [lam], ["x", "tau"], ["lambda"]))
        post = ca.solve(K, ca.vertcat(H @ qd, ca.SX.zeros(2)))[:NQ]  # (4.7)
        impacts.append(ca.Function(f"walker_impact_{mode}", [x], [ca.vertcat(q, post)], ["x_minus"], ["x_plus"]))
    ft = foot_positions(q, p)
    T = 0.5 * qd.T @ H @ qd
    U = (p.M + 2 * p.m) * p.g * q[1] - p.m * p.g * p.leg * (ca.cos(q[2]) + ca.cos(q[3]))
    return WalkerDynamics(
        ode=(odes[0], odes[1]), force=(forces[0], forces[1]), impact=(impacts[0], impacts[1]),
        energy=ca.Function("walker_energy", [x], [T + U]),
        feet=ca.Function("walker_feet", [x], [ft]),
    )
