"""The fictive crouch-gait patient of Section 7.2 (Tables 7.2–7.3, parameters after (7.31))."""

from __future__ import annotations

import math

from ..model.patient import GaitSettings, JointActuation, PatientModel, Segment

P_PRE_DEG = (20.0, 20.0)
"""p_pre = (π/9, π/9): the pre-operative lower knee bounds (Section 7.2.3)."""
P_NOM_DEG = (5.0, 5.0)
"""p_nom = (π/36, π/36)."""
OMEGA_DEG = ((0.0, 10.0), (0.0, 10.0))
"""Ω_p = [0, π/18]²."""

VARIATIONS = {
    "heavier": (1.2, 1.0, 20.0),
    "lighter": (0.8, 1.0, 20.0),
    "longer": (1.0, 1.2, 20.0),
    "shorter": (1.0, 0.8, 20.0),
    "no crouch": (1.0, 1.0, 0.0),
    "deep crouch": (1.0, 1.0, 30.0),
}
"""Patients the thesis never solves, for the cold starts: (mass scale, length scale, both knees'
p_pre in degrees) of ``thesis_patient().scaled(...)`` (``varied``)."""

TABLE_7_6 = {
    # p in degrees: (T1, T2 − T1, φ(g(p)))
    0.0: (0.604, 0.614, 0.2216),
    5.0: (0.545, 0.563, 0.2681),
    10.0: (0.487, 0.508, 0.3375),
    20.0: (0.396, 0.421, 0.5314),
}


def thesis_patient() -> PatientModel:
    """The 7-body walker with p = p_pre on both knees; hips without passive forces (7.16)."""
    upper = 2 * math.pi / 3
    hip = JointActuation(tau_max=100.0, damping=0.025, lower=-3.0, upper=3.0, passive=False)
    knee = JointActuation(
        tau_max=100.0, damping=0.025, lower=math.radians(P_PRE_DEG[0]), upper=upper,
        c_lower=30.0, c_upper=30.0, passive=True,
    )
    thigh = Segment(mass=10.48, com=(0.0, -0.1728), inertia=0.1388, length=0.4220)
    # Foot point: de Leva's shank length 0.434 m below the knee (docs/model_choices.md).
    shank = Segment(mass=4.218, com=(0.0, -0.2548), inertia=0.1413, length=0.434)
    return PatientModel(
        upper_body=Segment(mass=44.61, com=(0.0, 0.3436), inertia=0.2176),
        thigh_left=thigh,
        shank_left=shank,
        thigh_right=thigh,
        shank_right=shank,
        hip_left=hip,
        knee_left=knee,
        hip_right=hip,
        knee_right=knee,
        hip_offset=0.08091,
        gait=GaitSettings(friction=0.65, x_end=0.9, eps_pass=0.1, angle_bound=3.0, velocity_bound=10.0),
        parameters=("knee_left_lower", "knee_right_lower"),
        name="thesis-7.2-crouch",
    )


def varied(label: str) -> PatientModel:
    """The thesis patient varied as ``VARIATIONS[label]`` says, at its own p_pre."""
    mass, length, knee = VARIATIONS[label]
    return thesis_patient().scaled(mass=mass, length=length).with_p((math.radians(knee),) * 2)
