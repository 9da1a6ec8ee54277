"""Joint torques from normalized controls: passive reset forces (4.17), damping, (4.18)/(7.16).

Every constant comes from the patient vector θ (``parameters.THETA``); which joints have
passive reset forces is the model's topology, fixed in the graph.
"""

from __future__ import annotations

import casadi as ca

from ..model.parameters import JOINTS
from ..model.state import JOINT_Q
from .planar_chain import par


def passive_torques(passive: tuple[bool, ...], q: ca.SX, theta: ca.SX) -> ca.SX:
    """Normalized passive reset forces τ^pass = e^{-c(φ-b)} − e^{c̄(φ-b̄)} (4.17), (7.34);
    joints declared without passive forces (the thesis's hips) contribute zero."""
    out = []
    for name, on in zip(JOINTS, passive, strict=True):
        phi = q[JOINT_Q[name]]
        if on:
            out.append(ca.exp(-par(theta, f"{name}_c_lower") * (phi - par(theta, f"{name}_lower")))
                       - ca.exp(par(theta, f"{name}_c_upper") * (phi - par(theta, f"{name}_upper"))))
        else:
            out.append(ca.SX(0))
    return ca.vertcat(*out)


def actuated_torques(passive: tuple[bool, ...], q: ca.SX, qdot: ca.SX, u: ca.SX, theta: ca.SX) -> ca.SX:
    """τ_a = τ_max [u + τ^pass − β φ̇] for (hip_l, knee_l, hip_r, knee_r), (7.16a–d)."""
    pas = passive_torques(passive, q, theta)
    return ca.vertcat(*[
        par(theta, f"{name}_tau_max") * (u[i] + pas[i] - par(theta, f"{name}_damping") * qdot[JOINT_Q[name]])
        for i, name in enumerate(JOINTS)
    ])


def generalized_forces(passive: tuple[bool, ...], q: ca.SX, qdot: ca.SX, u: ca.SX, theta: ca.SX) -> ca.SX:
    """τ = (0, τ_a) ∈ R³ × R⁴: the floating base is not actuated (4.2)."""
    return ca.vertcat(ca.SX.zeros(3), actuated_torques(passive, q, qdot, u, theta))
