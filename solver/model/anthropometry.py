"""A patient model from body mass and height: segment parameters by published proportions.

Source: D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley 2009,
Table 4.1 (segment masses, centres of mass and radii of gyration after Dempster 1955) and
Fig. 4.1 (segment lengths as fractions of height after Drillis & Contini 1966). The walker's
segments (Section 7.2) map onto them as:

- upper body = HAT (head, arms, trunk): 0.678 M, centre of mass 0.626 of the hip–shoulder
  distance above the hip, radius of gyration 0.496 of it; hip at 0.530 H, shoulder at 0.818 H;
- thigh: 0.100 M, length 0.245 H, centre of mass 0.433 of it below the hip, gyration 0.323;
- shank = leg and foot: 0.061 M, centre of mass 0.606 of the knee–ankle length (0.246 H) below
  the knee, gyration 0.416 of it; its foot point (the model's contact, docs/model_choices.md) is at the
  ground, knee–ankle plus ankle height 0.039 H.

Scope: Dempster's cadavers were adult men; children carry a larger share of their mass in head
and trunk and have relatively shorter legs (Jensen 1989, J. Biomech. 22: 529–536), so for a child
these proportions are an approximation that a measured thigh or shank length corrects in part.
Joint strength scales with M·l and stride length with leg length from the thesis's adult
(Section 7.2: 74 kg, legs 0.856 m, τ_max 100 N·m, stride 0.9 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .patient import GaitSettings, JointActuation, PatientModel, Segment

HAT_MASS, HAT_COM, HAT_GYRATION = 0.678, 0.626, 0.496
THIGH_MASS, THIGH_COM, THIGH_GYRATION = 0.100, 0.433, 0.323
SHANK_MASS, SHANK_COM, SHANK_GYRATION = 0.061, 0.606, 0.416
HIP_HEIGHT, SHOULDER_HEIGHT = 0.530, 0.818
THIGH_LENGTH, LEG_LENGTH, ANKLE_HEIGHT = 0.245, 0.246, 0.039

THESIS_MASS_KG, THESIS_LEG_M = 74.0, 0.856
THESIS_TAU_MAX_NM, THESIS_STRIDE_M = 100.0, 0.9


@dataclass(frozen=True)
class Exam:
    """What a physical exam gives the model: size and the knees' flexion contractures."""

    body_mass_kg: float
    height_m: float
    knee_lower_deg: tuple[float, float] = (0.0, 0.0)
    """Lower virtual knee bounds (left, right): the knee flexion contracture."""
    thigh_length_m: float | None = None
    shank_length_m: float | None = None
    """Knee to the ground (the foot point); measured values replace the proportions."""
    stride_m: float | None = None
    name: str = "patient"

    def __post_init__(self) -> None:
        for f, lo, hi in (("body_mass_kg", 8.0, 150.0), ("height_m", 0.7, 2.1)):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi):
                raise ValueError(f"{f}: must be between {lo:g} and {hi:g}, got {v!r}")


def patient_from_exam(exam: Exam) -> PatientModel:
    """The walker of Section 7.2 for a patient of ``exam``'s size (Winter 2009, Table 4.1)."""
    M, H = float(exam.body_mass_kg), float(exam.height_m)
    thigh_len = exam.thigh_length_m or THIGH_LENGTH * H
    shank_len = exam.shank_length_m or (LEG_LENGTH + ANKLE_HEIGHT) * H
    knee_ankle = shank_len * LEG_LENGTH / (LEG_LENGTH + ANKLE_HEIGHT)
    trunk = (SHOULDER_HEIGHT - HIP_HEIGHT) * H

    def seg(mass: float, com: float, gyration: float, ref: float, length: float = 0.0) -> Segment:
        """Mass fraction, centre of mass and radius of gyration as fractions of ``ref`` (signed:
        up for the trunk, down for the legs)."""
        m = mass * M
        return Segment(mass=m, com=(0.0, com * ref), inertia=m * (gyration * ref) ** 2, length=length)

    upper = seg(HAT_MASS, HAT_COM, HAT_GYRATION, trunk)
    thigh = seg(THIGH_MASS, -THIGH_COM, THIGH_GYRATION, thigh_len, thigh_len)
    shank = seg(SHANK_MASS, -SHANK_COM, SHANK_GYRATION, knee_ankle, shank_len)
    leg = thigh_len + shank_len
    tau = THESIS_TAU_MAX_NM * (M / THESIS_MASS_KG) * (leg / THESIS_LEG_M)
    hip = JointActuation(tau_max=tau, damping=0.025, lower=-3.0, upper=3.0, passive=False)

    def knee(deg: float) -> JointActuation:
        return JointActuation(tau_max=tau, damping=0.025, lower=math.radians(deg), upper=2 * math.pi / 3)

    return PatientModel(
        upper_body=upper, thigh_left=thigh, shank_left=shank, thigh_right=thigh, shank_right=shank,
        hip_left=hip, knee_left=knee(exam.knee_lower_deg[0]), hip_right=hip, knee_right=knee(exam.knee_lower_deg[1]),
        hip_offset=0.08091 * leg / THESIS_LEG_M,
        gait=GaitSettings(x_end=exam.stride_m or THESIS_STRIDE_M * leg / THESIS_LEG_M),
        name=exam.name,
    )
