"""The physical exam a clinic brings: the patient's JSON form of ``POST /patients`` with ``exam``.

Declared once here (pydantic, strict, unknown fields rejected) and reused by the API and the
CLI (``gaitplan patient --exam``); :func:`solver.model.anthropometry.patient_from_exam` builds the
walker of Section 7.2 from it. No names or birth dates: age in years is all the model needs.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError
from pydantic.fields import FieldInfo

from .patient_json import parse_error


class Sex(StrEnum):
    female = "female"
    male = "male"


class GMFCS(StrEnum):
    """Gross Motor Function Classification System level (Palisano et al. 1997)."""

    I = "I"  # noqa: E741
    II = "II"
    III = "III"
    IV = "IV"
    V = "V"


class Topography(StrEnum):
    """Distribution of the motor impairment (SCPE 2000 classification words)."""

    unilateral_left = "unilateral_left"
    unilateral_right = "unilateral_right"
    bilateral_diplegia = "bilateral_diplegia"
    bilateral_quadriplegia = "bilateral_quadriplegia"
    bilateral = "bilateral"


def _num(lo: float, hi: float, words: str, unit: str) -> FieldInfo:
    """The range and description of a number field: ``Annotated[float, Strict(), _num(...)]``."""
    return Field(ge=lo, le=hi, allow_inf_nan=False, description=f"{words} [{unit}]")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PerSide(_Strict):
    left: Annotated[float, Strict(), _num(-10.0, 90.0, "left", "deg")]
    right: Annotated[float, Strict(), _num(-10.0, 90.0, "right", "deg")]


class Exam(_Strict):
    """A physical exam: size, the knees' flexion contractures and the clinical classification."""

    age_years: Annotated[float, Strict(), _num(2.0, 100.0, "age", "years")]
    sex: Sex | None = Field(default=None, description="not used by the model (Jensen's table is of boys)")
    body_mass_kg: Annotated[float, Strict(), _num(8.0, 150.0, "body mass", "kg")]
    height_m: Annotated[float, Strict(), _num(0.7, 2.1, "standing height", "m")]
    thigh_length_m: Annotated[
        float, Strict(), _num(0.1, 0.7, "measured thigh length, greater trochanter to knee joint line", "m")
    ] | None = None
    shank_length_m: Annotated[
        float, Strict(), _num(0.1, 0.7, "measured shank length, knee joint line to the floor", "m")
    ] | None = None
    knee_flexion_contracture_deg: PerSide = Field(
        description="fixed knee flexion deformity in degrees (0: extends fully; negative: hyperextends); "
        "the knees' lower virtual bounds b (4.17)")
    popliteal_angle_deg: PerSide | None = Field(
        default=None, description="popliteal angle (hamstring length); recorded and reported, not modelled "
        "(the walker has no muscles)")
    stride_length_m: Annotated[float, Strict(), _num(0.2, 2.0, "measured stride length", "m")] | None = Field(
        default=None, description="default: from leg length, as the thesis's adult (0.9 m for 0.856 m legs)")
    gmfcs: GMFCS | None = None
    topography: Topography | None = None
    notes: str | None = Field(default=None, max_length=2000, description="free text; no names or dates of birth")
    name: str = Field(default="patient", max_length=100, description="a label for the model, not the patient")

    @classmethod
    def parse(cls, data: object) -> Exam:
        """Validate the JSON form; ValueError ``field: message`` naming the first bad field."""
        try:
            return cls.model_validate(data)
        except ValidationError as e:
            raise parse_error(e) from None
