"""The walker of Section 7.2 for a child of a given age, mass and height (the physical exam).

Segment masses (fractions of body mass) for ages 6–18 follow Jensen's photogrammetry of boys:
R. K. Jensen, "Body segment mass, radius and radius of gyration proportions of children",
J. Biomech. 19 (1986) 359–368, and "Changes in segment inertia proportions between 4 and 20
years", J. Biomech. 22 (1989) 529–536 — the values at 6, 12, 15 and 18 years as tabulated in
github.com/wspr/body-segment-param (data/regr-mass/jensen1989-6yr.csv, jensen1986-12yr.csv,
data/scaled-mass/jensen1986-15yr.csv, data/regr-mass/jensen1989-18yr.csv), interpolated linearly
in age. From 18 on the adult table of the thesis's kind applies: D. A. Winter, *Biomechanics and
Motor Control of Human Movement*, 4th ed., 2009, Table 4.1 (Dempster 1955). The walker's segments map
onto them as upper body = head, neck, trunk and both arms (HAT); thigh; shank = leg and foot.

Not covered, and said in the README: centres of mass and radii of gyration are Dempster's adult
fractions at every age (Jensen's age-specific ones are not tabulated there); segment lengths are
Drillis & Contini's adult fractions of height (Winter Fig. 4.1), which overestimate a young
child's legs — measured thigh and shank lengths replace them; girls (Jensen measured boys); ages
below 6 take the 6-year masses. Strength scales with M·l and stride length with leg length from
the thesis's adult (Section 7.2: 74 kg, legs 0.856 m, τ_max 100 N·m, stride 0.9 m).
"""

from __future__ import annotations

import math

import numpy as np

from .exam import Exam, PerSide
from .patient import GaitSettings, JointActuation, PatientModel, Segment

JENSEN_AGES = (6.0, 12.0, 15.0, 18.0)
"""Ages (years) of Jensen's tabulated mass fractions."""
JENSEN_PERCENT = {  # % of body mass: head+neck, trunk, upper arm, forearm, hand, thigh, leg, foot
    6.0: (18.2, 43.0, 2.4, 1.3, 0.8, 8.5, 4.6, 1.9),
    12.0: (10.1, 41.7, 3.2, 1.7, 0.9, 11.0, 5.3, 2.1),
    15.0: (6.7, 41.6, 3.5, 1.7, 0.8, 12.1, 5.6, 2.1),
    18.0: (7.0, 44.6, 3.6, 1.9, 0.9, 11.4, 4.8, 1.7),
}
ADULT_AGE = 18.0
ADULT_THIGH_MASS, ADULT_SHANK_MASS = 0.100, 0.061
"""Winter 2009, Table 4.1: thigh; leg and foot (the HAT takes the rest, 0.678)."""
HAT_COM, HAT_GYRATION = 0.626, 0.496
"""Of the hip–shoulder distance, from the hip (Winter 2009, Table 4.1)."""
THIGH_COM, THIGH_GYRATION = 0.433, 0.323
SHANK_COM, SHANK_GYRATION = 0.606, 0.416
"""Of the knee–ankle distance, from the knee ('foot and leg', Winter 2009, Table 4.1)."""
HIP_HEIGHT, SHOULDER_HEIGHT = 0.530, 0.818
THIGH_LENGTH, LEG_LENGTH, ANKLE_HEIGHT = 0.245, 0.246, 0.039
"""Fractions of height (Drillis & Contini 1966, Winter 2009 Fig. 4.1)."""

THESIS_MASS_KG, THESIS_LEG_M = 74.0, 0.856
THESIS_TAU_MAX_NM, THESIS_STRIDE_M = 100.0, 0.9


def leg_mass_fractions(age_years: float) -> tuple[float, float]:
    """(thigh, shank + foot) as fractions of body mass at ``age_years``: Jensen's boys,
    interpolated in age (6-year values below 6), Winter's adult table from 18 on."""
    if age_years >= ADULT_AGE:
        return ADULT_THIGH_MASS, ADULT_SHANK_MASS
    thigh = [JENSEN_PERCENT[a][5] / 100 for a in JENSEN_AGES]
    shank = [(JENSEN_PERCENT[a][6] + JENSEN_PERCENT[a][7]) / 100 for a in JENSEN_AGES]
    a = float(np.clip(age_years, JENSEN_AGES[0], JENSEN_AGES[-1]))
    return float(np.interp(a, JENSEN_AGES, thigh)), float(np.interp(a, JENSEN_AGES, shank))


def patient_from_exam(exam: Exam) -> PatientModel:
    """The walker of Section 7.2 for the patient of ``exam``: total mass ``body_mass_kg``, leg
    length from ``height_m`` (or the measured lengths), the flexion contractures as the knees'
    lower virtual bounds b (4.17)."""
    M, H = float(exam.body_mass_kg), float(exam.height_m)
    thigh_len = exam.thigh_length_m or THIGH_LENGTH * H
    shank_len = exam.shank_length_m or (LEG_LENGTH + ANKLE_HEIGHT) * H
    knee_ankle = shank_len * LEG_LENGTH / (LEG_LENGTH + ANKLE_HEIGHT)
    trunk = (SHOULDER_HEIGHT - HIP_HEIGHT) * H
    thigh_frac, shank_frac = leg_mass_fractions(exam.age_years)
    hat_frac = 1.0 - 2 * (thigh_frac + shank_frac)

    def seg(frac: float, com: float, gyration: float, ref: float, length: float = 0.0) -> Segment:
        """Mass fraction, centre of mass and radius of gyration as fractions of ``ref`` (signed:
        up for the trunk, down for the legs)."""
        m = frac * M
        return Segment(mass=m, com=(0.0, com * ref), inertia=m * (gyration * ref) ** 2, length=length)

    upper = seg(hat_frac, HAT_COM, HAT_GYRATION, trunk)
    thigh = seg(thigh_frac, -THIGH_COM, THIGH_GYRATION, thigh_len, thigh_len)
    shank = seg(shank_frac, -SHANK_COM, SHANK_GYRATION, knee_ankle, shank_len)
    leg = thigh_len + shank_len
    tau = THESIS_TAU_MAX_NM * (M / THESIS_MASS_KG) * (leg / THESIS_LEG_M)
    hip = JointActuation(tau_max=tau, damping=0.025, lower=-3.0, upper=3.0, passive=False)

    def knee(deg: float) -> JointActuation:
        return JointActuation(tau_max=tau, damping=0.025, lower=math.radians(deg), upper=2 * math.pi / 3)

    contracture = exam.knee_flexion_contracture_deg
    return PatientModel(
        upper_body=upper, thigh_left=thigh, shank_left=shank, thigh_right=thigh, shank_right=shank,
        hip_left=hip, knee_left=knee(contracture.left), hip_right=hip, knee_right=knee(contracture.right),
        hip_offset=0.08091 * leg / THESIS_LEG_M,
        gait=GaitSettings(x_end=exam.stride_length_m or THESIS_STRIDE_M * leg / THESIS_LEG_M),
        name=exam.name,
    )


def exam_for(body_mass_kg: float, height_m: float, knee_lower_deg: tuple[float, float], age_years: float,
             name: str = "patient") -> Exam:
    """A minimal exam (benchmarks and tests that vary size and contractures)."""
    return Exam(age_years=age_years, body_mass_kg=body_mass_kg, height_m=height_m, name=name,
                knee_flexion_contracture_deg=PerSide(left=knee_lower_deg[0], right=knee_lower_deg[1]))
