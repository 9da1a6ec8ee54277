"""The left-stance phase as the right-stance one seen in a mirror.

The planar chain hangs both legs alike from the pelvis (``planar_chain.chain``), so swapping
the legs' coordinates, their torques and their sided constants maps phase 2 (left foot on the
ground) onto phase 1: f_left(x, u, θ) = P f_right(P x, P u, P θ) for every function of a
phase, where P swaps left and right. That holds wherever the topology is symmetric (the same
passive reset forces (4.17) on both sides). The OCP then compiles phase 1's functions only and
calls them through these permutations for phase 2: half the gcc work
(``tests/test_dynamics.py`` checks the identity at random states and patients).
"""

from __future__ import annotations

import casadi as ca

from ..model.parameters import THETA
from ..model.state import NQ, Q
from .multibody import Topology


def _swap_sides(name: str) -> str:
    return name.replace("left", "\0").replace("right", "left").replace("\0", "right")


_Q_MIRROR = [{Q.HIP_L: Q.HIP_R, Q.KNEE_L: Q.KNEE_R, Q.HIP_R: Q.HIP_L, Q.KNEE_R: Q.KNEE_L}.get(q, q) for q in Q]
X_MIRROR = [int(i) for i in _Q_MIRROR] + [NQ + int(i) for i in _Q_MIRROR]
"""x = (q, q̇) with the legs swapped."""
U_MIRROR = [2, 3, 0, 1]
"""τ_a = (hip_l, knee_l, hip_r, knee_r) with the legs swapped (``parameters.JOINTS``)."""
_NAMES = [p.name for p in THETA]
THETA_MIRROR = [_NAMES.index(_swap_sides(n)) for n in _NAMES]
"""θ with every sided constant taken from the other side."""
FEET_MIRROR = [2, 3, 0, 1, 6, 7, 4, 5]
"""``WalkerDynamics.feet`` = (x_l, y_l, x_r, y_r, ẋ_l, ẏ_l, ẋ_r, ẏ_r) with the feet swapped."""

_INPUT_MIRROR = {"x": X_MIRROR, "u": U_MIRROR, "theta": THETA_MIRROR}


def is_symmetric(topology: Topology) -> bool:
    """Whether both sides have the same passive reset forces, so that the mirror holds."""
    hip_l, knee_l, hip_r, knee_r = topology.passive
    return (hip_l, knee_l) == (hip_r, knee_r)


def mirrored(f: ca.Function, out: list[int] | None, name: str) -> ca.Function:
    """(inputs) → P_out f(P inputs): ``f``'s inputs, named ``x``, ``u`` or ``theta``, mirrored,
    and its single output permuted by ``out`` (None: left as it is, e.g. a ground reaction)."""
    args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    y = f(*[a[_INPUT_MIRROR[f.name_in(i)]] for i, a in enumerate(args)])
    return ca.Function(name, args, [y if out is None else y[out]], f.name_in(), f.name_out())
