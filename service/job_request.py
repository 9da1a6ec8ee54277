"""What a job is computed from, frozen when it is submitted (the ``jobs.request`` column), declared
once: POST /jobs writes it, the worker and the report read it. Later edits of the patient, its
interventions or its gaits do not change a job that was already submitted."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from solver.measured.gait import MeasuredGait
from solver.model.intervention import Intervention
from solver.model.patient import PatientModel

from .job_types import Options, options_of
from .models import Job


class CalibratedTo(BaseModel):
    """The calibration the patient's current model came from: its measured gait and the fit's RMS."""

    model_config = ConfigDict(extra="ignore", frozen=True)
    job_id: str
    gait: dict[str, Any] = Field(description="the measured gait (MeasuredGait's JSON form)")
    rms_deg: dict[str, float] = Field(default_factory=dict)
    poor_fit: bool = Field(default=False, description="the fit exceeded a limit of a good fit (poor_fit_because); "
                           "the version was saved with accept_poor_fit")
    poor_fit_threshold_deg: float | None = None
    poor_fit_because: list[str] = Field(default_factory=list, description="each limit the fit exceeds, in words")
    fitted: list[str] = Field(default_factory=list, description="the patient parameters the calibration fitted")


class UnreadableRequest(ValueError):
    """A job's stored request that does not validate: a 409 in the API, a failed job in a worker;
    the message names the fields, never their values."""


class FrozenRequest(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True)
    model: dict[str, Any] = Field(description="the patient model (PatientModel's JSON form), with the "
                                  "intervention's (or the calibration's) parameters")
    intervention: dict[str, Any] | None = Field(default=None, description="Intervention's JSON form")
    options: dict[str, Any] = Field(default_factory=dict, description="the job type's options")
    exam: dict[str, Any] | None = Field(default=None, description="the physical exam the patient was built from")
    gait: dict[str, Any] | None = Field(default=None, description="a calibration's measured gait")
    patient_parameters: list[str] | None = Field(default=None, description="a calibration's patient parameters")
    calibrated_to: CalibratedTo | None = None
    shown_gait: dict[str, Any] | None = Field(default=None, description="the patient's latest measured gait, where "
                                              "its model is not calibrated to one: drawn beside the model, not fitted")
    shown_gait_id: str | None = Field(default=None, description="its id: deleting that gait removes it here")

    @classmethod
    def of(cls, job: Job) -> FrozenRequest:
        """UnreadableRequest where the row no longer validates (damaged, or from another schema)."""
        try:
            return cls.model_validate(job.request)
        except ValidationError as e:
            fields = ", ".join(".".join(str(x) for x in err["loc"]) or "(the whole)" for err in e.errors()[:5])
            raise UnreadableRequest(f"job {job.id}: its stored request cannot be read (at {fields})") from None

    def stored(self) -> dict[str, Any]:
        """The column's JSON."""
        return self.model_dump(mode="json", exclude_none=True)

    def patient(self) -> PatientModel:
        return PatientModel.from_dict(self.model)

    @property
    def parameters(self) -> list[str]:
        return list(self.model.get("parameters") or [])

    def plan(self) -> Intervention | None:
        return Intervention.from_spec(self.intervention) if self.intervention else None

    def measured(self) -> MeasuredGait | None:
        """The measured gait the job fits (calibration) or draws beside the model (a later job)."""
        data = self.gait or (self.calibrated_to.gait if self.calibrated_to else None) or self.shown_gait
        return MeasuredGait.from_dict(data) if data else None

    def options_for(self, job_type: str) -> Options:
        return options_of(job_type, self.options)
