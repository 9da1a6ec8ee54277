"""The walker's state x = (q, q̇) of (7.15), its entries named once.

q = (x_p, y_p, φ_p, φ_h,l, φ_k,l, φ_h,r, φ_k,r): the pelvis (hip joint) position, the trunk
angle from the downward vertical, and the hip and knee angles of the left and the right leg
(Table 7.4); x = (q, q̇) ∈ R¹⁴. The dynamics, the OCP, the assessments, the exports and the
reports index q and x by these names.
"""

from __future__ import annotations

from enum import IntEnum


class Q(IntEnum):
    """Index of each generalized coordinate in q, and so of its value in x = (q, q̇) (7.15)."""

    XP = 0
    """x_p: the pelvis's forward position."""
    YP = 1
    """y_p: the pelvis's height."""
    PHI_P = 2
    """φ_p: the trunk (and pelvis) angle, backward positive."""
    HIP_L = 3
    """φ_h,l: the left hip, flexion positive."""
    KNEE_L = 4
    """φ_k,l: the left knee, flexion positive."""
    HIP_R = 5
    """φ_h,r: the right hip."""
    KNEE_R = 6
    """φ_k,r: the right knee."""


NQ = len(Q)
"""Generalized coordinates: 7."""
NX = 2 * NQ
"""States: q and q̇, 14."""

PELVIS = slice(Q.XP, Q.YP + 1)
"""(x_p, y_p), the pelvis position, in q (or x)."""

JOINT_Q = {"hip_left": Q.HIP_L, "knee_left": Q.KNEE_L, "hip_right": Q.HIP_R, "knee_right": Q.KNEE_R}
"""The angle in q of each actuated joint (``parameters.JOINTS``): j(i) of (4.18)."""
SIDE_Q = {side: (JOINT_Q[f"hip_{side}"], JOINT_Q[f"knee_{side}"]) for side in ("left", "right")}
"""(hip, knee) of each side in q."""


def qdot(i: int) -> int:
    """Index in x = (q, q̇) of q̇_i, the velocity of coordinate ``i`` (a ``Q``)."""
    return NQ + i
