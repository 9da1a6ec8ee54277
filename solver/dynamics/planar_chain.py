"""The walker's planar chain written out in CasADi SX, every patient constant a symbol of θ.

q = (x_p, y_p, φ_p, φ_h,l, φ_k,l, φ_h,r, φ_k,r) of (7.15). A segment hangs at its absolute angle
from the downward vertical: the upper body at φ_p, a thigh at φ_p + φ_h, a shank at
φ_p + φ_h − φ_k (knee flexion puts the foot behind the knee, docs/model_choices.md); each carries its centre
of mass at its local (c_x, c_y) and its inertia about it (Table 7.3). From the centres of mass
and angles follow the pieces of (4.6): H(q) = Σ m JᵀJ + I aaᵀ, the nonlinear effects
C(q, q̇) = Σ m Jᵀ(J̇q̇) + ∂V/∂q, and each foot point with its Jacobian. biorbd (RBDL) is the
oracle the tests compare these with at random θ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import casadi as ca

from ..model.parameters import SIDES, index
from ..model.state import PELVIS, SIDE_Q, Q

GRAVITY = 9.81


Sym = TypeVar("Sym", ca.SX, ca.MX)
"""A CasADi symbolic expression, SX (the dynamics) or MX (the NLP)."""


def par(theta: Sym, name: str) -> Sym:
    """The registry parameter ``name`` inside θ."""
    return theta[index(name)]


def _rot(angle: ca.SX, v: tuple[ca.SX | float, ca.SX | float]) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(c * v[0] - s * v[1], s * v[0] + c * v[1])


@dataclass(frozen=True)
class Body:
    mass: ca.SX
    inertia: ca.SX
    com: ca.SX
    """World position of the centre of mass (2,)."""
    angle: ca.SX
    """Absolute angle from the downward vertical."""


@dataclass(frozen=True)
class Chain:
    """The chain at symbolic q: its bodies and its joint points."""

    bodies: tuple[Body, ...]
    knee: dict[str, ca.SX]
    foot: dict[str, ca.SX]
    trunk_top: ca.SX


def chain(theta: ca.SX, q: ca.SX) -> Chain:
    """Bodies and points of the walker at q for the patient θ (Tables 7.2–7.3)."""
    hip = q[PELVIS]

    def com(seg: str) -> tuple[ca.SX, ca.SX]:
        return par(theta, f"{seg}_com_x"), par(theta, f"{seg}_com_y")

    def body(seg: str, origin: ca.SX, angle: ca.SX) -> Body:
        return Body(par(theta, f"{seg}_mass"), par(theta, f"{seg}_inertia"), origin + _rot(angle, com(seg)), angle)

    bodies = [body("upper_body", hip, q[Q.PHI_P])]
    knee, foot = {}, {}
    for side in SIDES:
        ih, ik = SIDE_Q[side]
        thigh_angle = q[Q.PHI_P] + q[ih]
        shank_angle = thigh_angle - q[ik]
        knee[side] = hip + _rot(thigh_angle, (0, -par(theta, f"thigh_{side}_length")))
        foot[side] = knee[side] + _rot(shank_angle, (0, -par(theta, f"shank_{side}_length")))
        bodies += [body(f"thigh_{side}", hip, thigh_angle), body(f"shank_{side}", knee[side], shank_angle)]
    top = hip + _rot(q[Q.PHI_P], (0, 2 * par(theta, "upper_body_com_y")))
    return Chain(tuple(bodies), knee, foot, top)


def mass_matrix_and_effects(theta: ca.SX, q: ca.SX, qd: ca.SX) -> tuple[ca.SX, ca.SX]:
    """H(q) and C(q, q̇) of H q̈ + C = τ + Gᵀλ (4.6): kinetic energy ½ Σ (m|ṗ|² + I θ̇²),
    potential Σ m g y."""
    n = q.numel()
    H = ca.SX.zeros(n, n)
    C = ca.SX.zeros(n)
    for b in chain(theta, q).bodies:
        J = ca.jacobian(b.com, q)
        a = ca.jacobian(b.angle, q)
        H += b.mass * (J.T @ J) + b.inertia * (a.T @ a)
        Jdot_qd = ca.jtimes(J @ qd, q, qd)
        C += b.mass * (J.T @ Jdot_qd) + b.mass * GRAVITY * J[1, :].T
    return H, C


def foot_kinematics(theta: ca.SX, q: ca.SX, qd: ca.SX, side: str) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The foot point, its Jacobian G and Ġq̇ (so that G q̈ + Ġq̇ is the foot's acceleration)."""
    p = chain(theta, q).foot[side]
    G = ca.jacobian(p, q)
    return p, G, ca.jtimes(G @ qd, q, qd)
