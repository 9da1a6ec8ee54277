"""Assessment functions φ(g(p)) of a gait (6.5a), (6.14a), each with the direction of "worse".

The thesis assesses with the OCP objective (7.31) because no clinical measure is established
(Section 6.2); the others are what gait labs read off a gait: speed, cadence, effort, knee load,
crouch. Each is a function of one solution of (7.32).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.parameters import THETA_INDEX
from ..model.state import Q, qdot
from ..ocp.solution import GaitSolution
from ..summaries import AssessmentSummary


@dataclass(frozen=True)
class Assessment:
    name: str
    unit: str
    higher_is_worse: bool
    description: str
    value: Callable[[Any], float]

    def describe(self) -> AssessmentSummary:
        return {
            "name": self.name, "unit": self.unit, "description": self.description,
            "worse": "higher" if self.higher_is_worse else "lower",
        }


def _objective(s: Any) -> float:
    return float(s.objective)


def _speed(s: GaitSolution) -> float:
    """Forward progression of the pelvis over the cycle, x_p(T2), divided by T2."""
    return float(s.phases[1].x[-1][Q.XP] - s.phases[0].x[0][Q.XP]) / s.T2


def _knee_torque(s: GaitSolution, tau_max: tuple[float, float], damping: tuple[float, float]) -> float:
    """max |τ_knee| of (7.16b/d): τ_max (u + τ^pass − β φ̇) at the control nodes, in N·m, with the
    knees' τ_max and β the solution was solved with (an intervention may change them)."""
    tau_max, damping = knee_constants(s, (tau_max, damping))
    peak = 0.0
    for ph in s.phases:
        x, u, pas = np.asarray(ph.x), np.asarray(ph.u), np.asarray(ph.passive)
        for side, (qi, ui) in enumerate(((Q.KNEE_L, 1), (Q.KNEE_R, 3))):
            tau = tau_max[side] * (u[:, ui] + pas[:, ui] - damping[side] * x[:, qdot(qi)])
            peak = max(peak, float(np.max(np.abs(tau))))
    return peak


def _stance_knee_flexion(s: GaitSolution) -> float:
    """Time average of the stance knee's angle (right in phase 1, left in phase 2), in degrees."""
    total, span = 0.0, 0.0
    for ph, qi in zip(s.phases, (Q.KNEE_R, Q.KNEE_L), strict=True):
        t, q = np.asarray(ph.t), np.asarray(ph.x)[:, qi]
        total += float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(t)))
        span += float(t[-1] - t[0])
    return math.degrees(total / span)


def gait_assessments(tau_max: tuple[float, float] = (100.0, 100.0),
                     damping: tuple[float, float] = (0.025, 0.025)) -> dict[str, Assessment]:
    """The assessments of a gait solution; knee torque needs the patient's (7.16) constants."""
    items = [
        Assessment("objective", "1", True, "OCP objective (7.31): duration weight · T2 + effort", _objective),
        Assessment("walking_speed", "m/s", False, "forward progression of the pelvis per gait cycle / T2", _speed),
        Assessment("cycle_duration", "s", True, "duration T2 of the gait cycle (both phases)", lambda s: float(s.T2)),
        Assessment("effort", "1", True, "∫ Σ u² dt over the cycle, the effort term of (7.31)",
                   lambda s: float(s.effort)),
        Assessment("peak_knee_torque", "N·m", True, "largest |knee torque| (7.16b/d) at the control nodes",
                   lambda s: _knee_torque(s, tau_max, damping)),
        Assessment("mean_stance_knee_flexion", "deg", True, "time-averaged knee flexion of the stance leg (crouch)",
                   _stance_knee_flexion),
    ]
    return {a.name: a for a in items}


ASSESSMENT_NAMES = tuple(gait_assessments())


def assessment_for(model: Any, name: str) -> Assessment:
    """The assessment ``name`` for a patient model; ValueError naming 'assessment' otherwise."""
    if name not in ASSESSMENT_NAMES:
        raise ValueError(f"assessment: unknown {name!r}; choose one of {', '.join(ASSESSMENT_NAMES)}")
    kl, kr = model.joint("knee_left"), model.joint("knee_right")
    return gait_assessments((kl.tau_max, kr.tau_max), (kl.damping, kr.damping))[name]


def knee_constants(s: GaitSolution, default: tuple[tuple[float, float], tuple[float, float]]
                   ) -> tuple[tuple[float, float], tuple[float, float]]:
    """(τ_max, β) of both knees the solution was solved with (its θ; an intervention may change
    them), else ``default``."""
    if not s.theta:
        return default
    t = s.theta
    return ((t[THETA_INDEX["knee_left_tau_max"]], t[THETA_INDEX["knee_right_tau_max"]]),
            (t[THETA_INDEX["knee_left_damping"]], t[THETA_INDEX["knee_right_damping"]]))


OBJECTIVE = Assessment("objective", "1", True, "the lower level's objective", _objective)
"""For any lower-level problem (the rocket car's T)."""
