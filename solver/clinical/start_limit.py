"""Measures a model gait does not predict: an angle at the cycle's start that (7.19) holds at its
limit. At t = 0 every passive joint's reset force may be at most ε_pass (7.19a, 7.19b): the joint
lies at least |log ε_pass|/c inside its virtual bound. Where the optimum presses against that
limit, the right foot's initial contact (t = 0) and the left foot's off (the same instant) have the
angle the contracture and ε_pass set, not one the gait chose.
"""

from __future__ import annotations

import math

import numpy as np

from ..measured.gait import Q_OF_CHANNEL
from ..model.kinematics import positions_at
from ..model.parameters import THETA_INDEX
from ..model.patient import PatientModel
from ..model.state import JOINT_Q
from ..ocp.solution import GaitSolution
from .measures import Value

AT_LIMIT_RAD = 1e-4
"""How close to the limit of (7.19) an angle at t = 0 counts as held there: IPOPT's final barrier
point lies some 1e-6 inside an active bound, an inactive one degrees away."""
SAME_VALUE_DEG = 0.05
"""A measure equal to a held angle within this is that angle (a minimum in stance at foot off)."""


def held_angles(sol: GaitSolution, model: PatientModel) -> dict[str, float]:
    """Clinical channel (``knee_flexion_right``, …) → its angle in degrees at t = 0, for each
    passive joint of ``model`` (the topology) that (7.19) holds at its limit there."""
    if not sol.theta:
        return {}
    theta = np.asarray(sol.theta)
    q0 = positions_at(sol, np.array([0.0]))[0]
    log_eps = abs(math.log(theta[THETA_INDEX["eps_pass"]]))
    out: dict[str, float] = {}
    for channel, (i, sign, offset) in Q_OF_CHANNEL.items():
        joint = next((j for j, q in JOINT_Q.items() if q == i), None)
        if joint is None or not model.joint(joint).passive:
            continue
        lo = theta[THETA_INDEX[f"{joint}_lower"]] + log_eps / theta[THETA_INDEX[f"{joint}_c_lower"]]
        hi = theta[THETA_INDEX[f"{joint}_upper"]] - log_eps / theta[THETA_INDEX[f"{joint}_c_upper"]]
        if min(q0[i] - lo, hi - q0[i]) < AT_LIMIT_RAD:
            out[channel.value] = sign * math.degrees(q0[i]) + offset
    return out


def held_measures(sol: GaitSolution, model: PatientModel, values: dict[str, Value]) -> frozenset[str]:
    """The keys of ``values`` whose value is an angle (7.19) holds at t = 0 (``held_angles``)."""
    held = held_angles(sol, model)
    out = set()
    for key, v in values.items():
        for channel, angle in held.items():
            curve, side = channel.rsplit("_", 1)
            if key.startswith(curve) and v.side == side and abs(v.value - angle) < SAME_VALUE_DEG:
                out.add(key)
    return frozenset(out)
