"""HTTP schemas (pydantic); the patient model is the solver's own declaration, units in the field names.

A patient is a pseudonym and a model; there is no field for a name or a birth date, and
unknown fields are rejected (``extra='forbid'``), so none can be smuggled in either.
"""

from __future__ import annotations

import datetime as dt
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from solver.bilevel.assessment import ASSESSMENT_NAMES
from solver.model.exam import Exam
from solver.model.parameters import INTERVENABLE
from solver.model.patient_json import PatientJSON

from .job_types import JobType, Pseudonym
from .lifecycle import JobState

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


def _utc(t: dt.datetime) -> dt.datetime:
    """A stored time as UTC: SQLite gives its timestamps back without their offset."""
    return t.replace(tzinfo=dt.UTC) if t.tzinfo is None else t.astimezone(dt.UTC)


UTCTime = Annotated[dt.datetime, AfterValidator(_utc)]
"""Every time an answer carries: UTC, with its offset, on SQLite as on Postgres."""


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


if TYPE_CHECKING:
    PatientModelIn = BaseModel
    """What a checker sees of the model below, generated at run time."""
else:
    PatientModelIn = PatientJSON
    """The solver's patient JSON form (solver/model/patient_json.py), generated from the registry."""


class PatientBody(Strict):
    """A patient's model, or the physical exam it is built from (solver/model/anthropometry.py)."""

    model: PatientModelIn | None = Field(default=None, description="the walker's parameters, every one given")
    exam: Exam | None = Field(default=None, description="the physical exam: the model is built from it")

    @model_validator(mode="after")
    def _one(self) -> PatientBody:
        if (self.model is None) == (self.exam is None):
            raise ValueError("give either model or exam, not both and not neither")
        return self


class PatientCreate(PatientBody):
    id: Pseudonym


class PatientUpdate(PatientBody):
    pass


class NewVersion(Strict):
    calibration_job_id: Annotated[str, Field(pattern=r"^[0-9a-fA-F-]{1,36}$",
                                             description="a succeeded calibrate job of this patient")]
    accept_poor_fit: bool = Field(default=False, description="save a calibration whose fit is poor (its result's "
                                  "poor_fit); without it such a job is a 409")


class PatientVersionOut(BaseModel):
    version: int
    source: str
    created_at: UTCTime
    model: dict[str, Any]


class GaitOut(BaseModel):
    id: str
    patient_id: str
    format: str
    sha256: str
    """Of the uploaded file: how a lab tells which of its recordings this is (its name is not kept)."""
    summary: dict[str, Any]
    created_at: UTCTime
    links: dict[str, str]


class PatientSummary(BaseModel):
    id: str
    created_at: UTCTime
    updated_at: UTCTime
    href: str


class PatientOut(BaseModel):
    id: str
    model: dict[str, Any]
    """The current model (derived from the exam when one was given)."""
    exam: dict[str, Any] | None
    version: int
    p_preop_deg: list[float]
    parameters: list[str]
    created_at: UTCTime
    updated_at: UTCTime


ParameterName = Annotated[str, Field(max_length=64, description="a registry name: " + ", ".join(INTERVENABLE))]
Values = Annotated[list[Finite], Field(max_length=16)]
Interval = Annotated[list[Finite], Field(min_length=2, max_length=2, description="[lo, hi]")]
Intervals = Annotated[list[Interval], Field(max_length=16)]


class InterventionCreate(Strict):
    """What the operation changes (registry names), the plan and its uncertainty set, each value
    in its parameter's unit (degrees for angles); ``p_nominal_deg``/``box_deg`` for angles only."""

    parameters: Annotated[list[ParameterName], Field(max_length=16)] | None = Field(
        default=None, description="the patient parameters the operation changes (default: the model's)")
    p_nominal: Values | None = Field(default=None, description="the plan p_nom, one value per parameter, "
                                     "in its unit")
    box: Intervals | None = Field(default=None, description="the uncertainty set Ω_p, [lo, hi] per parameter")
    p_nominal_deg: Values | None = Field(default=None, description="p_nom in degrees (angle parameters only)")
    box_deg: Intervals | None = Field(default=None, description="Ω_p in degrees (angle parameters only)")
    assessment: str = Field(default="objective", max_length=64, description="one of " + ", ".join(ASSESSMENT_NAMES))


class InterventionOut(BaseModel):
    id: str
    patient_id: str
    parameters: list[str]
    units: list[str]
    p_nominal: list[float]
    box: list[list[float]]
    p_nominal_deg: list[float] | None = None
    box_deg: list[list[float]] | None = None
    assessment: str
    created_at: UTCTime


class SolutionLink(BaseModel):
    id: int
    role: str
    href: str


class JobSolutionOut(BaseModel):
    """A solution a job produced or used: its role, p in the parameters' units, φ, and its exports."""

    role: str
    id: int
    p_deg: list[float]
    objective: float
    links: dict[str, str]


class ReportLinkOut(BaseModel):
    url: str = Field(description="the report, readable without the API key until it expires")
    expires_at: str


class AuditEventOut(BaseModel):
    id: int
    key_id: int = Field(description="0: a signed report link")
    action: str
    route: str
    resource_ids: dict[str, Any]
    status: int
    at: UTCTime


class KeyOut(BaseModel):
    id: int
    prefix: str = Field(description="the key's first characters (never the key itself)")
    admin: bool
    revoked: bool
    created_at: UTCTime


class NewKeyOut(BaseModel):
    key: str = Field(description="shown once; stored only as its hash")


class RevokedKeyOut(BaseModel):
    id: int
    revoked: bool


class JobOut(BaseModel):
    id: str
    type: JobType
    state: JobState
    patient_id: str
    intervention_id: str | None
    gait_id: str | None = Field(default=None, description="the measured gait a calibration fits")
    progress: dict[str, Any]
    error: str | None
    attempts: int
    created_at: UTCTime
    started_at: UTCTime | None
    finished_at: UTCTime | None
    timings: dict[str, float | None]
    links: dict[str, str]
    solutions: list[SolutionLink] | None = Field(
        default=None, description="GET /jobs/{id} of a finished job: every solution it produced or used")
