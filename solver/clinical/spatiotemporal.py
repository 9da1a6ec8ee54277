"""Speed, cadence, step and stride of a model gait, also dimensionless (Hof 1996: speed / √(g·L),
cadence / √(g/L), length / L, with L the leg length thigh + shank), as Schwartz et al. (2008)
report them. The stride length is prescribed by the OCP (x_end of (7.28)); the step lengths are
the distances between the feet at each initial contact."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.kinematics import POINT_NAMES, joint_points, positions_at
from ..model.patient import PatientModel
from ..model.state import Q
from ..ocp.solution import GaitSolution

G = 9.81
_FOOT = {side: POINT_NAMES.index(f"foot_{side}") for side in ("left", "right")}


@dataclass(frozen=True)
class Spatiotemporal:
    speed_m_s: float
    cadence_steps_min: float
    stride_length_m: float
    step_length_m: dict[str, float]
    leg_length_m: float
    swing_clearance_m: dict[str, float]
    """Per side, the swing foot's lowest height over the middle of its swing (``MID_SWING``): the
    model's foot is the shank's end point, held above the ground by (7.22), (7.24c); 0 means it grazes
    the floor, where a real foot, with its toes, would catch."""

    @property
    def dimensionless_speed(self) -> float:
        return self.speed_m_s / math.sqrt(G * self.leg_length_m)

    @property
    def dimensionless_cadence(self) -> float:
        return self.cadence_steps_min / 60.0 / math.sqrt(G / self.leg_length_m)

    def dimensionless_step_length(self, side: str) -> float:
        return self.step_length_m[side] / self.leg_length_m


def leg_length(model: PatientModel) -> float:
    """Mean of both legs' thigh + shank length (hip centre to the model's foot point), m."""
    return float(np.mean([getattr(model, f"thigh_{s}").length + getattr(model, f"shank_{s}").length
                          for s in ("left", "right")]))


MID_SWING = (0.2, 0.8)
"""The part of a swing (as fractions of it) over which ``swing_clearance_m`` is the lowest height:
without lift-off and landing, where the foot is at the ground by definition."""


def spatiotemporal(sol: GaitSolution, model: PatientModel) -> Spatiotemporal:
    """Of a solution, with the segments it was solved for (``model.with_p(sol.p)``)."""
    m = model.with_p(sol.p) if sol.p else model
    pts = joint_points(m, positions_at(sol, np.array([sol.T1, sol.T2])))
    fl, fr = _FOOT["left"], _FOOT["right"]
    steps = {"left": float(pts[0, fl, 0] - pts[0, fr, 0]), "right": float(pts[1, fr, 0] - pts[1, fl, 0])}
    stride = float(sol.phases[1].x[-1][Q.XP] - sol.phases[0].x[0][Q.XP])
    # the left foot swings in phase 1 (0, T1), the right in phase 2 (T1, T2)
    clearance = {}
    for side, (a, b) in (("left", (0.0, sol.T1)), ("right", (sol.T1, sol.T2))):
        t = a + (b - a) * np.linspace(*MID_SWING, 61)
        clearance[side] = float(np.min(joint_points(m, positions_at(sol, t))[:, _FOOT[side], 1]))
    return Spatiotemporal(speed_m_s=stride / sol.T2, cadence_steps_min=120.0 / sol.T2, stride_length_m=stride,
                          step_length_m=steps, leg_length_m=leg_length(m), swing_clearance_m=clearance)
