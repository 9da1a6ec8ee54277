"""The job types, declared once: each type's options (a pydantic model; the request body is a union
on ``type``, so options that do not apply to a type are a 422), whether it needs an
intervention, how it fans out over the workers, and its words. The API schema, the limits, the
worker's dispatch (worker/runner.py ``RUNNERS``, checked complete at import) and the report's
title derive from it."""

from __future__ import annotations

import builtins
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PlainValidator, create_model

from solver.bilevel.gradient import METHOD_HELP, Method
from solver.bilevel.starts import STARTS_WORDS, StartSet
from solver.calibration.fit import EVALUATIONS_RANGE, MAX_EVALUATIONS
from solver.model.parameters import CALIBRATABLE, CALIBRATION_DEFAULT

from .params import PSEUDONYM, UUID


class JobType(StrEnum):
    preop = "preop"
    predict = "predict"
    worst_case = "worst_case"
    classical = "classical"
    best_treatment = "best_treatment"
    sweep = "sweep"
    switched_gait = "switched_gait"
    calibrate = "calibrate"


class Options(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


def _starts(v: object) -> int | str:
    """What the solver reads (``starts.StartSet``), a count as a JSON number."""
    words = f"expected {STARTS_WORDS}, a count as a number"
    if isinstance(v, bool) or not isinstance(v, (int, str)) or (isinstance(v, str) and (len(v) > 16 or v.isdecimal())):
        raise ValueError(words)
    StartSet.parse(v)  # the count against the box's points: check_limits, where the box is known
    return v


Starts = Annotated[Any, PlainValidator(_starts, json_schema_input_type=int | str)]


class NoOptions(Options):
    """This type has no options."""


class UpperLevelOptions(Options):
    """What every job with an upper level (gradient.Method) takes."""

    method: Method = Field(default=Method.auto, strict=False, description=METHOD_HELP)


class AnalysisOptions(UpperLevelOptions):
    starts: Starts = Field(default=1, description="upper-level starts: K, 'corners', 'centre' or 'grid:K'")
    parallel: bool = Field(default=True, description="one start per worker task")


class ClassicalOptions(UpperLevelOptions):
    starts: Starts = Field(default=1, description="upper-level starts of the Training Approach it is compared with")
    samples: int = Field(default=0, ge=0, le=20, description="interior scenarios")


class SweepOptions(Options):
    points_per_axis: int = Field(default=5, ge=2, le=21, description="grid points per parameter")
    parts: int = Field(default=2, ge=1, le=16, description="worker tasks that share the grid, claiming one "
                       "point at a time (one per worker process)")


class SwitchedOptions(Options):
    indicators: Literal["omniscient", "subsequent"] = Field(
        default="omniscient", description="switching indicators (5.10) or (5.14); 'involved' (5.12) needs "
        "symmetric jumps, which the walker's impacts are not")
    guess_steps: int = Field(default=4, ge=1, le=20, description="stance phases of the initial guess")
    homotopy_iterations: int | None = Field(
        default=None, ge=1, le=20, description="stop after this many NLPs of γ ← ργ (default: until "
        "γ ≤ 1e-5, 10 NLPs as in Section 7.1.6)")


class CalibrateOptions(Options):
    fit: list[Annotated[str, Field(max_length=64)]] = Field(
        default=list(CALIBRATION_DEFAULT), min_length=1, max_length=4,
        description="registry names to fit to the measured gait, any of " + ", ".join(CALIBRATABLE))
    max_evaluations: int = Field(default=MAX_EVALUATIONS, ge=EVALUATIONS_RANGE[0], le=EVALUATIONS_RANGE[1],
                                 description="BOBYQA evaluations at most")


@dataclass(frozen=True)
class JobTypeSpec:
    type: JobType
    words: str
    """What the report calls it: 'The {words} finished.'"""
    description: str
    options: builtins.type[Options]
    needs_intervention: bool
    fans_out: Literal["starts", "grid"] | None = None
    """Parts over the workers: one per BOBYQA start, or a share of the sweep's grid."""
    needs_gait: bool = False
    """It takes a measured gait of the patient (``gait_id``)."""
    range_words: str = "may land anywhere in {box}"
    """What the intervention's box is to this analysis, in the report (``{box}``: the box in words):
    where the surgery's inaccuracy may take the operation, or the range a best treatment is searched in."""


JOB_TYPE_NAMES = frozenset(t.value for t in JobType)
JOB_TYPES: dict[JobType, JobTypeSpec] = {s.type: s for s in (
    JobTypeSpec(JobType.preop, "pre-operative gait", "the pre-operative gait g(p_pre) (7.32)", NoOptions, False),
    JobTypeSpec(JobType.predict, "prediction", "the post-operative gait at p_nom, by homotopy from p_pre",
                NoOptions, True, range_words="may land anywhere in {box} (not analysed here: a prediction solves "
                "the plan alone)"),
    JobTypeSpec(JobType.worst_case, "worst case", "the worst gait over the box (Training Approach)",
                AnalysisOptions, True, "starts"),
    JobTypeSpec(JobType.classical, "classical comparison", "the classical worst case over scenarios, beside "
                "the Training Approach", ClassicalOptions, True),
    JobTypeSpec(JobType.best_treatment, "best treatment", "the best p over the box (the same bilevel "
                "problem, minimised)", AnalysisOptions, True, "starts",
                range_words="the best treatment searched for in {box} (how accurately it could be operated is not "
                "analysed)"),
    JobTypeSpec(JobType.sweep, "sweep", "the assessment on a grid over the box", SweepOptions, True, "grid"),
    JobTypeSpec(JobType.switched_gait, "switched gait", "the switched OCP of the walker (Chapter 5, Section "
                "7.1.6)", SwitchedOptions, False),
    JobTypeSpec(JobType.calibrate, "calibration", "the patient parameters whose gait matches a measured gait "
                "(bilevel: BOBYQA over the fit, the gait OCP below)", CalibrateOptions, False, needs_gait=True),
)}

InterventionId = Annotated[str, Field(pattern=UUID, description="an intervention of this patient")]
Pseudonym = Annotated[str, Field(pattern=PSEUDONYM, description="the clinic's pseudonymous id (no names)")]


class JobRequest(BaseModel):
    """What every job type's request body has; ``_request`` narrows each field for its type."""

    model_config = ConfigDict(extra="forbid", strict=True)

    type: str
    """The job type's value (a ``Literal`` in each type's model)."""
    patient_id: str
    intervention_id: str | None = None
    gait_id: str | None = None
    options: Options


def _request(spec: JobTypeSpec) -> type[JobRequest]:
    # Field definitions built at run time: pydantic's create_model, beyond what a checker sees.
    tag: Any = Literal[spec.type.value]
    intervention: Any = (InterventionId | None, Field(default=None, description="needed")) \
        if spec.needs_intervention else (None, Field(default=None, description="this type takes none"))
    gait: Any = (Annotated[str, Field(pattern=UUID, description="a measured gait of this patient "
                                      "(POST /patients/{id}/gaits)")], ...) if spec.needs_gait \
        else (None, Field(default=None, description="this type takes none"))
    return create_model(
        f"{''.join(w.title() for w in spec.type.value.split('_'))}Job",
        __base__=JobRequest,
        __doc__=spec.description + (" (needs an intervention)" if spec.needs_intervention else ""),
        type=(tag, ...),
        patient_id=(Pseudonym, ...),
        intervention_id=intervention,
        gait_id=gait,
        options=(spec.options, Field(default_factory=spec.options)),
    )


JOB_REQUESTS = tuple(_request(s) for s in JOB_TYPES.values())
if TYPE_CHECKING:
    JobCreate = JobRequest
    """What a checker sees of the union below: the base every member derives from."""
else:
    JobCreate = Annotated[JOB_REQUESTS[0] | JOB_REQUESTS[1] | JOB_REQUESTS[2] | JOB_REQUESTS[3]
                          | JOB_REQUESTS[4] | JOB_REQUESTS[5] | JOB_REQUESTS[6] | JOB_REQUESTS[7],
                          Field(discriminator="type")]
assert len(JOB_REQUESTS) == 8, "JobCreate names every job type"


def options_of(job_type: str, stored: dict[str, Any] | None) -> Options:
    """A stored job's options as its type's model (keys of older rows that no longer apply are
    dropped; the defaults are the API's)."""
    model = JOB_TYPES[JobType(job_type)].options
    return model.model_validate({k: v for k, v in (stored or {}).items() if k in model.model_fields}, strict=False)
