"""Rigid multi-body dynamics of the walker as CasADi SX functions of (x, u, θ).

Phase 1 has the right foot fixed to the ground, phase 2 the left (Section 7.2.2). For each phase:
the forward dynamics with the contact constraint (4.6), the constraint force λ of (7.20)–(7.21),
and the inelastic impact map (4.7) onto that contact. Every patient constant is an entry of θ
(``parameters.THETA``), so the functions, and the NLP built from them, are the same for every
patient of one topology (which joints have passive reset forces): a new patient compiles nothing.

The contact (4.6) holds at acceleration level, so integration error lets the stance foot drift
off the ground between nodes (a held-out asymmetric patient sank 1.3 mm, linearly, over a
phase). Two remedies, both the identity wherever the foot is on the ground and at rest:
``project`` puts the state back on the contact at the end of each shooting interval (the
default, ``OCPOptions.contact_projection``), and Baumgarte's γ = −Ġq̇ − 2α G q̇ − α² (0, y_foot)
pulls a drifting foot back at rate α (``OCPOptions.contact_stabilisation``).

``biorbd_dynamics`` builds the same functions through biorbd-casadi (RBDL) for one patient's
numbers: the transcription before θ, kept for comparison (``OCPOptions.dynamics``).
"""

from __future__ import annotations

import locale
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import biorbd_casadi as biorbd
import casadi as ca

from ..model.parameters import JOINTS, SIDES, THETA
from ..model.patient import PatientModel
from ..model.state import NQ, NX, PELVIS
from .planar_chain import chain, foot_kinematics, mass_matrix_and_effects
from .torques import generalized_forces, passive_torques

NU = 4
NTHETA = len(THETA)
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
class Topology:
    """What the graph depends on beyond θ."""

    passive: tuple[bool, bool, bool, bool]
    """Passive reset forces (4.17) at hip_l, knee_l, hip_r, knee_r."""

    @classmethod
    def of(cls, model: PatientModel) -> Topology:
        hl, kl, hr, kr = (model.joint(j).passive for j in JOINTS)
        return cls(passive=(hl, kl, hr, kr))


@dataclass(frozen=True)
class PhaseDynamics:
    """SX functions of one single-support phase."""

    ode: ca.Function
    """(x, u, θ) → ẋ = f_j(x, u, p), (7.32e) with (4.6)."""
    ground_reaction: ca.Function
    """(x, u, θ) → λ = (λ_x, λ_y) on the stance foot, (7.20)–(7.21)."""
    impact: ca.Function
    """(x⁻, θ) → x⁺: perfect inelastic collision of this phase's stance foot, (4.7)."""
    project: ca.Function
    """(x, θ) → x back on the contact: the stance foot's height to 0 and its velocity to 0, by the
    least (mass-weighted) change of q and q̇; the identity where the contact holds."""


@dataclass(frozen=True)
class WalkerDynamics:
    phases: tuple[PhaseDynamics, PhaseDynamics]
    feet: ca.Function
    """(x, θ) → (x_l, y_l, x_r, y_r, ẋ_l, ẏ_l, ẋ_r, ẏ_r): foot points and their velocities."""
    passive: ca.Function
    """(x, θ) → normalized passive reset forces of the four joints, (4.17)/(7.34)."""
    bodies: ca.Function
    """(q, θ) → 2×6 matrix of joint points (pelvis origin, knee_l, foot_l, knee_r, foot_r, trunk top)."""


def _spd_solve(R: ca.SX, rhs: ca.SX) -> ca.SX:
    """H⁻¹ rhs for H = RᵀR (upper Cholesky factor R)."""
    return ca.solve(R, ca.solve(R.T, rhs))


def contact_dynamics(
    H: ca.SX, C: ca.SX, G: ca.SX, gamma: ca.SX, tau: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """Solve the KKT system (4.6) for q̈ and λ by the Schur complement of H:
    H q̈ + C = τ + Gᵀλ and G q̈ = γ (tested against RBDL's ForwardDynamicsConstraintsDirect)."""
    R = ca.chol(H)
    hi_gt = _spd_solve(R, G.T)
    hi_r = _spd_solve(R, tau - C)
    lam = ca.solve(G @ hi_gt, gamma - G @ hi_r)
    return hi_r + hi_gt @ lam, lam


def impact_velocity(H: ca.SX, G: ca.SX, qd_minus: ca.SX) -> ca.SX:
    """q̇⁺ of the perfect inelastic impact (4.7): H(q̇⁺ − q̇⁻) = GᵀΛ, G q̇⁺ = 0."""
    R = ca.chol(H)
    hi_gt = _spd_solve(R, G.T)
    impulse = ca.solve(G @ hi_gt, -G @ qd_minus)
    return qd_minus + hi_gt @ impulse


def projection(inertia_and_jacobian: ca.Function, x: ca.SX, theta: ca.SX, foot: ca.SX) -> ca.SX:
    """(q⁺, q̇⁺) = (q − H⁻¹G_yᵀ(G_y H⁻¹ G_yᵀ)⁻¹ y_foot, q̇⁺ of (4.7) at q⁺): one Newton step of the
    foot's height onto the ground in the metric of H(q), then the impact map's velocity
    projection at the corrected posture. ``inertia_and_jacobian``: (x, θ) → (H, G)."""
    q, qd = x[:NQ], x[NQ:]
    H, G = inertia_and_jacobian(x, theta)
    gy = G[1, :]
    hi_gy = _spd_solve(ca.chol(H), gy.T)
    q_on = q - hi_gy * (foot[1] / (gy @ hi_gy))
    H_on, G_on = inertia_and_jacobian(ca.vertcat(q_on, qd), theta)
    return ca.vertcat(q_on, impact_velocity(H_on, G_on, qd))


def stabilised_gamma(G: ca.SX, dG_qd: ca.SX, qd: ca.SX, foot: ca.SX, alpha: float) -> ca.SX:
    """γ of (4.6) with Baumgarte terms: −Ġq̇ − 2α G q̇ − α² (0, y_foot)."""
    if alpha == 0:
        return -dG_qd
    return -dG_qd - 2 * alpha * (G @ qd) - alpha**2 * ca.vertcat(0, foot[1])


Parts = Callable[[ca.SX, ca.SX, str], tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]]
"""(q, q̇, stance side) → (H, C, G, Ġq̇, foot point)."""


def _assemble(parts: Parts, passive: tuple[bool, ...], alpha: float, x: ca.SX, u: ca.SX, theta: ca.SX,
              feet: ca.SX, bodies: ca.SX) -> WalkerDynamics:
    q, qd = x[:NQ], x[NQ:]
    tau = generalized_forces(passive, q, qd, u, theta)
    phases = []
    for side in STANCE:
        H, C, G, dG_qd, foot = parts(q, qd, side)
        qdd, lam = contact_dynamics(H, C, G, stabilised_gamma(G, dG_qd, qd, foot, alpha), tau)
        phases.append(PhaseDynamics(
            ode=ca.Function(f"ode_{side}", [x, u, theta], [ca.vertcat(qd, qdd)], ["x", "u", "theta"], ["xdot"]),
            ground_reaction=ca.Function(f"grf_{side}", [x, u, theta], [lam], ["x", "u", "theta"], ["lambda"]),
            impact=ca.Function(f"impact_{side}", [x, theta], [ca.vertcat(q, impact_velocity(H, G, qd))],
                               ["x", "theta"], ["x_plus"]),
            project=ca.Function(f"project_{side}", [x, theta],
                                [projection(ca.Function("HG", [x, theta], [H, G]), x, theta, foot)],
                                ["x", "theta"], ["x_on_contact"]),
        ))
    return WalkerDynamics(
        phases=(phases[0], phases[1]),
        feet=ca.Function("feet", [x, theta], [feet], ["x", "theta"], ["feet"]),
        passive=ca.Function("passive", [x, theta], [passive_torques(passive, q, theta)], ["x", "theta"],
                            ["tau_pass"]),
        bodies=ca.Function("bodies", [q, theta], [bodies], ["q", "theta"], ["points"]),
    )


def build_dynamics(topology: Topology, stabilisation: float = 0.0) -> WalkerDynamics:
    """Every SX function the OCP needs, once per topology; ``stabilisation`` is Baumgarte's α (1/s)."""
    x, u, theta = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("theta", NTHETA)
    q, qd = x[:NQ], x[NQ:]
    H, C = mass_matrix_and_effects(theta, q, qd)

    def parts(q_: ca.SX, qd_: ca.SX, side: str) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        foot, G, dG_qd = foot_kinematics(theta, q_, qd_, side)
        return H, C, G, dG_qd, foot

    ch = chain(theta, q)
    feet = ca.vertcat(ch.foot["left"], ch.foot["right"],
                      ca.jtimes(ch.foot["left"], q, qd), ca.jtimes(ch.foot["right"], q, qd))
    bodies = ca.horzcat(q[PELVIS], ch.knee["left"], ch.foot["left"], ch.knee["right"], ch.foot["right"], ch.trunk_top)
    return _assemble(parts, topology.passive, stabilisation, x, u, theta, feet, bodies)


def biorbd_dynamics(model: PatientModel, stabilisation: float = 0.0) -> WalkerDynamics:
    """The same functions through biorbd-casadi (RBDL) with ``model``'s segment numbers baked in
    (θ still gives the joints' constants): one graph per patient."""
    from ..model.biomod import biomod

    x, u, theta = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("theta", NTHETA)
    q, qd = x[:NQ], x[NQ:]
    mq, mqd = ca.MX.sym("q", NQ), ca.MX.sym("qd", NQ)
    rbdl: dict[str, ca.Function] = {}
    for side in STANCE:
        m = load_biorbd(biomod(model, side))
        jac = m.rigidContactsJacobian(mq)
        acc = m.rigidContactsAcceleration(mq, mqd, ca.MX.zeros(NQ))
        foot = m.markers(mq)[[n.to_string() for n in m.markerNames()].index(f"{side.capitalize()}Foot")].to_mx()
        rbdl[side] = ca.Function("parts", [mq, mqd], [
            m.massMatrix(mq).to_mx(), m.NonLinearEffect(mq, mqd).to_mx(),
            ca.vertcat(*[g.to_mx() for g in jac])[:2, :], ca.vertcat(*[a.to_mx() for a in acc])[:2], foot[:2],
        ]).expand()

    def parts(q_: ca.SX, qd_: ca.SX, side: str) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        H, C, G, dG_qd, foot = rbdl[side](q_, qd_)
        return H, C, G, dG_qd, foot

    free = load_biorbd(biomod(model, None))
    names = [n.to_string() for n in free.markerNames()]
    markers, vel = free.markers(mq), free.markersVelocity(mq, mqd)
    pos = {s: markers[names.index(f"{s.capitalize()}Foot")].to_mx()[:2] for s in SIDES}
    v = {s: vel[names.index(f"{s.capitalize()}Foot")].to_mx()[:2] for s in SIDES}
    feet = ca.Function("feet_mx", [mq, mqd], [ca.vertcat(pos["left"], pos["right"], v["left"], v["right"])]).expand()
    knees = [free.globalJCS(mq, free.getBodyBiorbdId(f"{s}Shank")).trans().to_mx()[:2] for s in ("Left", "Right")]
    top = free.globalJCS(mq, 0).to_mx() @ ca.DM([0, 2 * model.upper_body.com[1], 0, 1])
    pts = ca.Function("bodies_mx", [mq], [ca.horzcat(mq[PELVIS], knees[0], pos["left"], knees[1], pos["right"],
                                                     top[:2])]).expand()
    return _assemble(parts, Topology.of(model).passive, stabilisation, x, u, theta, feet(q, qd), pts(q))
