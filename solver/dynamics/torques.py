"""Joint torques from normalized controls: passive reset forces (4.17), damping, (4.18)/(7.16)."""

from __future__ import annotations

import casadi as ca

from ..model.patient import JOINTS, PatientModel

JOINT_Q_INDEX = {"hip_left": 3, "knee_left": 4, "hip_right": 5, "knee_right": 6}
"""Index of each actuated joint's angle in q (7.15); j(i) of (4.18)."""


def passive_torques(model: PatientModel, q: ca.SX, b: ca.SX) -> ca.SX:
    """Normalized passive reset forces τ^pass = e^{-c(φ-b)} − e^{c̄(φ-b̄)} (4.17), (7.34).

    ``b`` holds the eight virtual bounds in ``BOUND_NAMES`` order; joints declared without
    passive forces (the thesis's hips) contribute zero.
    """
    out = []
    for i, name in enumerate(JOINTS):
        a = model.joint(name)
        phi = q[JOINT_Q_INDEX[name]]
        if a.passive:
            out.append(ca.exp(-a.c_lower * (phi - b[2 * i])) - ca.exp(a.c_upper * (phi - b[2 * i + 1])))
        else:
            out.append(ca.SX(0))
    return ca.vertcat(*out)


def actuated_torques(model: PatientModel, q: ca.SX, qdot: ca.SX, u: ca.SX, b: ca.SX) -> ca.SX:
    """τ_a = τ_max [u + τ^pass − β φ̇] for (hip_l, knee_l, hip_r, knee_r), (7.16a–d)."""
    pas = passive_torques(model, q, b)
    out = []
    for i, name in enumerate(JOINTS):
        a = model.joint(name)
        out.append(a.tau_max * (u[i] + pas[i] - a.damping * qdot[JOINT_Q_INDEX[name]]))
    return ca.vertcat(*out)


def generalized_forces(model: PatientModel, q: ca.SX, qdot: ca.SX, u: ca.SX, b: ca.SX) -> ca.SX:
    """τ = (0, τ_a) ∈ R³ × R⁴: the floating base is not actuated (4.2)."""
    return ca.vertcat(ca.SX.zeros(3), actuated_torques(model, q, qdot, u, b))
