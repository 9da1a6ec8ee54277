"""Rigid multi-body dynamics of the walker through biorbd-casadi (RBDL), as CasADi SX functions.

Phase 1 has the right foot fixed to the ground, phase 2 the left (Section 7.2.2). For each phase:
the forward dynamics with the contact constraint (4.6), the constraint force λ of (7.20)–(7.21),
and the inelastic impact map (4.7) onto that contact. All functions are expanded to SX once per
model so that their derivatives are cheap; they take x = (q, q̇) ∈ R¹⁴ (7.15).
"""

from __future__ import annotations

import locale
import tempfile
from dataclasses import dataclass
from pathlib import Path

import biorbd_casadi as biorbd
import casadi as ca

from ..model.biomod import biomod
from ..model.patient import PatientModel
from .torques import generalized_forces, passive_torques

NQ = 7
NX = 14
NU = 4
NB = 8
STANCE = ("right", "left")
"""Stance foot of phase 1 and phase 2."""


def load_biorbd(text: str) -> biorbd.Model:
    """A biorbd model from bioMod text (biorbd reads files only). biorbd's reader switches the
    process to the C locale; the caller's is restored, or every later ``open`` without an
    encoding (and ``subprocess`` text) would be ASCII."""
    saved = locale.setlocale(locale.LC_ALL)
    try:
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "model.bioMod"
            path.write_text(text)
            return biorbd.Model(str(path))
    finally:
        locale.setlocale(locale.LC_ALL, saved)


@dataclass(frozen=True)
class PhaseDynamics:
    """SX functions of one single-support phase."""

    ode: ca.Function
    """(x, u, b) → ẋ = f_j(x, u, p), (7.32e) with (4.6)."""
    ground_reaction: ca.Function
    """(x, u, b) → λ = (λ_x, λ_y) on the stance foot, (7.20)–(7.21)."""
    impact: ca.Function
    """x⁻ → x⁺: perfect inelastic collision of this phase's stance foot, (4.7)."""


@dataclass(frozen=True)
class WalkerDynamics:
    phases: tuple[PhaseDynamics, PhaseDynamics]
    feet: ca.Function
    """x → (x_l, y_l, x_r, y_r, ẋ_l, ẏ_l, ẋ_r, ẏ_r): foot points and their velocities."""
    passive: ca.Function
    """(x, b) → normalized passive reset forces of the four joints, (4.17)/(7.34)."""
    bodies: ca.Function
    """q → 2×6 matrix of joint points (pelvis origin, knee_l, foot_l, knee_r, foot_r, trunk top)."""


def _spd_solve(R: ca.SX, rhs: ca.SX) -> ca.SX:
    """H⁻¹ rhs for H = RᵀR (upper Cholesky factor R)."""
    return ca.solve(R, ca.solve(R.T, rhs))


def contact_dynamics(
    H: ca.SX, C: ca.SX, G: ca.SX, dG_qd: ca.SX, tau: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """Solve the KKT system (4.6) for q̈ and λ by the Schur complement of H.

    H q̈ + C = τ + Gᵀλ and G q̈ = γ = −Ġq̇; same result as RBDL's
    ForwardDynamicsConstraintsDirect at a third of the operations (tested against it).
    """
    R = ca.chol(H)
    hi_gt = _spd_solve(R, G.T)
    hi_r = _spd_solve(R, tau - C)
    lam = ca.solve(G @ hi_gt, -dG_qd - G @ hi_r)
    return hi_r + hi_gt @ lam, lam


def impact_velocity(H: ca.SX, G: ca.SX, qd_minus: ca.SX) -> ca.SX:
    """q̇⁺ of the perfect inelastic impact (4.7): H(q̇⁺ − q̇⁻) = GᵀΛ, G q̇⁺ = 0."""
    R = ca.chol(H)
    hi_gt = _spd_solve(R, G.T)
    impulse = ca.solve(G @ hi_gt, -G @ qd_minus)
    return qd_minus + hi_gt @ impulse


def build_dynamics(model: PatientModel) -> WalkerDynamics:
    """Build every SX function the OCP needs, once per patient model."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    b = ca.SX.sym("b", NB)
    q, qd = x[:NQ], x[NQ:]
    tau = generalized_forces(model, q, qd, u, b)

    mq = ca.MX.sym("q", NQ)
    mqd = ca.MX.sym("qd", NQ)
    phases = []
    free = load_biorbd(biomod(model, None))
    for side in STANCE:
        m = load_biorbd(biomod(model, side))
        # RBDL's pieces of (4.6): H(q), C(q, q̇), the contact Jacobian G and G'q̇ (= −γ).
        jac = m.rigidContactsJacobian(mq)
        acc = m.rigidContactsAcceleration(mq, mqd, ca.MX.zeros(NQ))
        parts = ca.Function(
            "parts",
            [mq, mqd],
            [
                m.massMatrix(mq).to_mx(),
                m.NonLinearEffect(mq, mqd).to_mx(),
                ca.vertcat(*[g.to_mx() for g in jac])[:2, :],
                ca.vertcat(*[a.to_mx() for a in acc])[:2],
            ],
        ).expand()
        Hm, Cv, G, dG_qd = parts(q, qd)
        qdd, lam = contact_dynamics(Hm, Cv, G, dG_qd, tau)
        Hq, _, Gq, _ = parts(q, ca.SX.zeros(NQ))
        phases.append(
            PhaseDynamics(
                ode=ca.Function(
                    f"ode_{side}", [x, u, b], [ca.vertcat(qd, qdd)], ["x", "u", "b"], ["xdot"]
                ),
                ground_reaction=ca.Function(
                    f"grf_{side}", [x, u, b], [lam], ["x", "u", "b"], ["lambda"]
                ),
                impact=ca.Function(
                    f"impact_{side}", [x], [ca.vertcat(q, impact_velocity(Hq, Gq, qd))], ["x"], ["x_plus"]
                ),
            )
        )
    markers = free.markers(mq)
    names = [n.to_string() for n in free.markerNames()]
    vel = free.markersVelocity(mq, mqd)
    il, ir = names.index("LeftFoot"), names.index("RightFoot")
    pos_l, pos_r = markers[il].to_mx(), markers[ir].to_mx()
    vel_l, vel_r = vel[il].to_mx(), vel[ir].to_mx()
    feet_mx = ca.vertcat(pos_l[:2], pos_r[:2], vel_l[:2], vel_r[:2])
    feet = ca.Function("feet_mx", [mq, mqd], [feet_mx]).expand()

    knees = [free.globalJCS(mq, free.getBodyBiorbdId(f"{s}Shank")).trans().to_mx() for s in ("Left", "Right")]
    top = free.globalJCS(mq, 0).to_mx() @ ca.DM([0, 2 * model.upper_body.com[1], 0, 1])
    joints = ca.horzcat(mq[:2], knees[0][:2], pos_l[:2], knees[1][:2], pos_r[:2], top[:2])
    bodies = ca.Function("bodies_mx", [mq], [joints]).expand()
    return WalkerDynamics(
        phases=(phases[0], phases[1]),
        feet=ca.Function("feet", [x], [feet(q, qd)], ["x"], ["feet"]),
        passive=ca.Function("passive", [x, b], [passive_torques(model, q, b)], ["x", "b"], ["tau_pass"]),
        bodies=ca.Function("bodies", [q], [bodies(q)], ["q"], ["points"]),
    )
