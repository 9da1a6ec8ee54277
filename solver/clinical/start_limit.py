"""Measures a model gait does not predict: an angle at the cycle's start that (7.19) holds at its
limit. At t = 0 each passive joint's reset force may be at most ε_pass (7.19a, 7.19b; the knees
in the thesis's model): the joint lies at least |log ε_pass|/c inside its virtual bound. Where the
optimum presses against that limit, the right foot's initial contact (t = 0) and the left foot's
off (the same instant) have the angle the bound and ε_pass set, not one the gait chose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..measured.gait import Q_OF_CHANNEL
from ..model.kinematics import positions_at
from ..model.parameters import THETA_INDEX
from ..model.patient import PatientModel
from ..model.state import JOINT_Q
from ..ocp.solution import GaitSolution
from .cycle import SideCycle
from .measures import Value

AT_LIMIT_RAD = 1e-4
"""How close to the limit of (7.19) an angle at t = 0 counts as held there: IPOPT's final barrier
point lies some 1e-6 inside an active bound, an inactive one degrees away."""
SAME_VALUE_DEG = 0.5
"""A measure equal to a held angle within this is that angle: a minimum in stance at the left foot's
off (t = 0, between two samples of its cycle: linear interpolation there is some 0.1–0.3° off)."""
RANGES = {"knee_range_of_motion": "knee_flexion"}
"""Measures that are a curve's range: held where the curve's least or largest value is held."""


@dataclass(frozen=True)
class Held:
    """An angle (7.19) holds at t = 0, in degrees with clinical signs, and the virtual bound it
    keeps |log ε_pass|/c away from."""

    angle_deg: float
    bound_deg: float


def held_angles(sol: GaitSolution, model: PatientModel) -> dict[str, Held]:
    """Clinical channel (``knee_flexion_right``, …) → its held angle at t = 0, for each passive
    joint of ``model`` (the topology) that (7.19) holds at its limit there."""
    if not sol.theta:
        return {}
    theta = np.asarray(sol.theta)
    q0 = positions_at(sol, np.array([0.0]))[0]
    log_eps = abs(math.log(theta[THETA_INDEX["eps_pass"]]))
    out: dict[str, Held] = {}
    for channel, (i, sign, offset) in Q_OF_CHANNEL.items():
        joint = next((j for j, q in JOINT_Q.items() if q == i), None)
        if joint is None or not model.joint(joint).passive:
            continue
        lo_bound, hi_bound = theta[THETA_INDEX[f"{joint}_lower"]], theta[THETA_INDEX[f"{joint}_upper"]]
        lo = lo_bound + log_eps / theta[THETA_INDEX[f"{joint}_c_lower"]]
        hi = hi_bound - log_eps / theta[THETA_INDEX[f"{joint}_c_upper"]]
        for limit, bound in ((lo, lo_bound), (hi, hi_bound)):
            if abs(q0[i] - limit) < AT_LIMIT_RAD:
                out[channel.value] = Held(sign * math.degrees(q0[i]) + offset, sign * math.degrees(bound) + offset)
    return out


def held_measures(sol: GaitSolution, model: PatientModel, values: dict[str, Value],
                  cycles: dict[str, SideCycle]) -> dict[str, Held]:
    """The keys of ``values`` whose value is an angle (7.19) holds at t = 0, or the range of a curve
    one of whose ends it is (``RANGES``), with that angle."""
    held = held_angles(sol, model)
    out: dict[str, Held] = {}
    for key, v in values.items():
        for channel, h in held.items():
            curve, side = channel.rsplit("_", 1)
            if v.side != side:
                continue
            if key.startswith(curve) and abs(v.value - h.angle_deg) < SAME_VALUE_DEG:
                out[key] = h
            elif RANGES.get(v.measure.name) == curve and side in cycles:
                y = cycles[side].curves[curve]
                if min(abs(float(np.min(y)) - h.angle_deg), abs(float(np.max(y)) - h.angle_deg)) < SAME_VALUE_DEG:
                    out[key] = h
    return out
