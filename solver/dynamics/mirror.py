"""The left-stance phase as the right-stance one seen in a mirror.

The planar chain hangs both legs alike from the pelvis (``planar_chain.chain``), so swapping
the legs' coordinates, their torques and their sided constants maps phase 2 (left foot on the
ground) onto phase 1: f_left(x, u, θ) = P f_right(P x, P u, P θ) for every function of a
phase, where P swaps left and right. That holds wherever the topology is symmetric (the same
passive reset forces (4.17) on both sides). The OCP then compiles phase 1's functions only:
phase 2's shooting intervals (7.32e) are phase 1's with the permutations around each whole
interval, its ground reactions (7.20)–(7.21) and impact map (7.32f) likewise. Half the gcc
work, and an evaluation costs what the unmirrored one does (``benchmarks/parametric_ocp.py``'s
``mirror_evaluation_ratio``; ``tests/test_dynamics.py`` checks the identity at random states
and patients, ``tests/test_gait_ocp.py`` the whole NLP).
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
Permutation = list[int] | None
"""Of one input or output of a function (None: it is not permuted)."""


def is_symmetric(topology: Topology) -> bool:
    """Whether both sides have the same passive reset forces, so that the mirror holds."""
    hip_l, knee_l, hip_r, knee_r = topology.passive
    return (hip_l, knee_l) == (hip_r, knee_r)


def mirrored(f: ca.Function, inputs: list[Permutation], outputs: list[Permutation], name: str) -> ca.Function:
    """(inputs) → P f(P inputs): each input and output of ``f`` permuted as given."""
    args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    out = f(*[a if p is None else a[p] for a, p in zip(args, inputs, strict=True)])
    ys = list(out) if isinstance(out, (list, tuple)) else [out]
    return ca.Function(name, args, [y if p is None else y[p] for y, p in zip(ys, outputs, strict=True)],
                       f.name_in(), f.name_out())


def mirrored_interval(F: ca.Function, name: str) -> ca.Function:
    """A shooting interval (x0, u0, u1, h, θ) → (x(h), swing heights) of the other stance phase
    (``multiple_shooting.rk4_interval``): one permutation per interval, not per RK4 stage."""
    return mirrored(F, [X_MIRROR, U_MIRROR, U_MIRROR, None, THETA_MIRROR], [X_MIRROR, None], name)


def mirrored_ground_reaction(G: ca.Function, name: str) -> ca.Function:
    """(x, u, θ) → λ (7.20)–(7.21) of the other stance foot; λ is in world axes, so not permuted."""
    return mirrored(G, [X_MIRROR, U_MIRROR, THETA_MIRROR], [None], name)


def mirrored_impact(f: ca.Function, name: str) -> ca.Function:
    """(x⁻, θ) → x⁺ (7.32f) of the other foot's landing."""
    return mirrored(f, [X_MIRROR, THETA_MIRROR], [X_MIRROR], name)
