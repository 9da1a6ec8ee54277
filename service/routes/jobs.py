"""Jobs: POST → 202 + Location, poll GET, DELETE cancels; results and every solution as JSON/CSV."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Any

from fastapi import APIRouter, Header, HTTPException, Request
from fastapi.responses import JSONResponse
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from solver.bilevel.starts import n_starts
from solver.calibration.fit import check_fit
from solver.model.parameters import to_units

from .. import lifecycle
from ..auth import DB, Tenant
from ..error_words import logged_reason
from ..job_request import FrozenRequest
from ..job_results import JobResult
from ..job_types import JOB_TYPES, AnalysisOptions, CalibrateOptions, ClassicalOptions, JobCreate, JobType, SweepOptions
from ..json_body import JsonTextRoute
from ..lifecycle import ACTIVE, FINAL, JobState
from ..models import Job, JobSolution, Solution
from ..models import Tenant as TenantRow
from ..params import Limit, StateFilter, Uuid
from ..schemas import JobOut, JobSolutionOut, SolutionLink
from ..storage import request_hash
from ..validation import patient_model, unprocessable, unprocessable_at
from .gaits import get_gait, latest_gait
from .patients import calibration_of, commit_for_patient, get_intervention, get_patient


def check_calibration(model: dict[str, Any], fit: list[str]) -> tuple[str, ...]:
    """The fitted parameters, checked against the patient (422 naming options.fit)."""
    try:
        return check_fit(patient_model(model), fit, "options.fit")
    except ValueError as e:
        unprocessable((), e)

router = APIRouter(tags=["jobs"], route_class=JsonTextRoute)


def job_out(j: Job) -> JobOut:
    def utc(t: dt.datetime | None) -> dt.datetime | None:
        return t.replace(tzinfo=dt.UTC) if t is not None and t.tzinfo is None else t

    def span(a: dt.datetime | None, b: dt.datetime | None) -> float | None:
        a, b = utc(a), utc(b)
        return (b - a).total_seconds() if a and b else None

    end = j.finished_at or (dt.datetime.now(dt.UTC) if j.started_at else None)
    links = {"self": f"/jobs/{j.id}", "report": f"/jobs/{j.id}/report"}
    if j.state == JobState.succeeded:
        links |= {"result": f"/jobs/{j.id}/result", "solutions": f"/jobs/{j.id}/solutions",
                  "export_zip": f"/jobs/{j.id}/export.zip"}
    return JobOut(
        id=j.id, type=JobType(j.type), state=JobState(j.state), patient_id=j.patient_id,
        intervention_id=j.intervention_id, gait_id=j.gait_id,
        progress=j.progress or {}, error=j.error, attempts=j.attempts, created_at=j.created_at,
        started_at=j.started_at, finished_at=j.finished_at,
        timings={"queued_s": span(j.created_at, j.started_at), "running_s": span(j.started_at, end),
                 "total_s": span(j.created_at, j.finished_at)},
        links=links,
    )


def get_job(s: DB, tenant: str, job_id: str) -> Job:
    j = s.get(Job, job_id)
    if j is None or j.tenant_id != tenant:
        raise HTTPException(404, f"job {job_id!r} not found")  # the id's pattern bounds what is echoed
    return j


def check_limits(s: DB, tenant: str, settings: Any, body: Any, spec: dict[str, Any] | None) -> None:
    """The tenant's limits: grid points per sweep and BOBYQA starts (422), active jobs (429)."""
    lim = settings.limits((s.get(TenantRow, tenant) or TenantRow(limits=None)).limits)
    dim = len(spec["parameters"]) if spec else 0
    opts = body.options
    if isinstance(opts, SweepOptions) and opts.points_per_axis ** dim > lim["max_sweep_points"]:
        unprocessable((),
                      f"options.points_per_axis: {opts.points_per_axis}^{dim} grid points exceed this "
                      f"clinic's limit max_sweep_points = {lim['max_sweep_points']}")
    if isinstance(opts, (AnalysisOptions, ClassicalOptions)):
        try:
            k = n_starts(dim, opts.starts)
        except ValueError as e:
            unprocessable(("options",), f"options.{e}")
        if k > lim["max_starts"]:
            unprocessable((), f"options.starts: {k} starts exceed this clinic's limit "
                                                 f"max_starts = {lim['max_starts']}")
    active = s.scalar(select(func.count()).select_from(Job).where(Job.tenant_id == tenant, Job.state.in_(ACTIVE)))
    if active >= lim["max_active_jobs"]:
        raise HTTPException(429, f"{active} jobs are queued or running; this clinic's limit is max_active_jobs = "
                                 f"{lim['max_active_jobs']}: retry when one has finished", {"Retry-After": "30"})


def _same_key(s: DB, tenant: str, key: str, digest: str) -> JSONResponse | None:
    """The job already submitted with this Idempotency-Key (a 422 if for another body)."""
    old = s.scalar(select(Job).where(Job.tenant_id == tenant, Job.idempotency_key == key))
    if old is None:
        return None
    if old.request_hash != digest:
        unprocessable_at(("header", "idempotency-key"), "Idempotency-Key: already used for a different request body",
                         key)
    return JSONResponse(job_out(old).model_dump(mode="json"), 202, {"Location": f"/jobs/{old.id}"})


@router.post("/jobs", status_code=202, response_model=JobOut)
def submit(body: JobCreate, request: Request, tenant: Tenant, s: DB,
           idempotency_key: Annotated[str | None, Header(max_length=200)] = None) -> JSONResponse:
    digest = request_hash(body.model_dump(mode="json"))
    if idempotency_key and (seen := _same_key(s, tenant, idempotency_key, digest)) is not None:
        return seen
    kind = JOB_TYPES[JobType(body.type)]
    p = get_patient(s, tenant, body.patient_id)
    model, spec = dict(p.model), None
    if kind.needs_intervention:
        if body.intervention_id is None:
            unprocessable(("intervention_id",), f"intervention_id: a {body.type} job needs an intervention")
        spec = get_intervention(s, tenant, body.patient_id, body.intervention_id).spec
        model["parameters"] = spec["parameters"]
    gait, patient_parameters, calibrated = None, None, None
    if kind.needs_gait:
        opts, gait_id = body.options, body.gait_id
        # Only the calibration takes a gait: its model requires gait_id and has CalibrateOptions.
        assert isinstance(opts, CalibrateOptions) and gait_id is not None
        gait = get_gait(s, tenant, body.patient_id, gait_id).data
        patient_parameters = model.get("parameters")
        model["parameters"] = list(check_calibration(model, opts.fit))
    else:
        calibrated = calibration_of(s, tenant, p)
    shown = latest_gait(s, tenant, p.id) if calibrated is None and not kind.needs_gait else None
    shown_id, shown_gait = shown if shown is not None else (None, None)
    check_limits(s, tenant, request.app.state.settings, body, spec)
    frozen = FrozenRequest(model=model, intervention=spec, options=body.options.model_dump(mode="json"),
                           exam=p.exam or None, gait=gait, patient_parameters=patient_parameters,
                           calibrated_to=calibrated, shown_gait=shown_gait, shown_gait_id=shown_id)
    j = lifecycle.submit(Job(
        id=str(uuid.uuid4()), tenant_id=tenant, type=body.type, patient_id=body.patient_id,
        intervention_id=body.intervention_id, gait_id=getattr(body, "gait_id", None),
        request=frozen.stored(), idempotency_key=idempotency_key, request_hash=digest))
    s.add(j)
    try:
        commit_for_patient(s, tenant, body.patient_id)
    except IntegrityError:  # the same key submitted at the same moment: the first one's job
        s.rollback()
        if idempotency_key and (seen := _same_key(s, tenant, idempotency_key, digest)) is not None:
            return seen
        raise
    try:
        request.app.state.enqueue(j.id)
    except Exception as e:  # the broker is down: the job is not silently left queued
        why = logged_reason("job queue", e)
        lifecycle.could_not_enqueue(s, j, why)
        raise HTTPException(503, why) from None
    return JSONResponse(job_out(j).model_dump(mode="json"), 202, {"Location": f"/jobs/{j.id}"})


@router.get("/jobs", response_model=list[JobOut])
def list_jobs(tenant: Tenant, s: DB, state: StateFilter = None, limit: Limit = 100) -> list[JobOut]:
    q = select(Job).where(Job.tenant_id == tenant)
    if state:
        q = q.where(Job.state == state)
    return [job_out(j) for j in s.scalars(q.order_by(Job.created_at.desc()).limit(min(limit, 1000)))]


@router.get("/jobs/{job_id}", response_model=JobOut)
def read_job(job_id: Uuid, tenant: Tenant, s: DB) -> JobOut:
    j = get_job(s, tenant, job_id)
    out = job_out(j)
    if j.state not in FINAL:  # polled while it runs: the links come with the finished job
        return out
    rows = s.execute(select(JobSolution.solution_id, JobSolution.role).where(JobSolution.job_id == job_id)
                     .order_by(JobSolution.solution_id)).all()
    out.solutions = [SolutionLink(id=r.solution_id, role=r.role, href=f"/solutions/{r.solution_id}") for r in rows]
    return out


@router.delete("/jobs/{job_id}", response_model=JobOut, status_code=202)
def cancel_job(job_id: Uuid, tenant: Tenant, s: DB) -> JobOut:
    """Queued: cancelled at once. Running: stops at its next iteration step (homotopy step,
    BOBYQA evaluation or sweep point). Cancelled: unchanged. Succeeded or failed: 409."""
    j = get_job(s, tenant, job_id)
    if j.state not in (JobState.succeeded, JobState.failed):
        j = lifecycle.cancel(s, j)
    if j.state in (JobState.succeeded, JobState.failed):
        raise HTTPException(409, f"job {job_id} has {j.state}: there is nothing to cancel")
    return job_out(j)


@router.get("/jobs/{job_id}/result", response_model=None, responses={200: {
    "model": JobResult, "description": "the job's result, by job type (service/job_results.py); results stored by "
    "earlier versions may lack fields added since"}})
def job_result(job_id: Uuid, tenant: Tenant, s: DB) -> dict[str, Any]:
    """The result as the worker stored it, declared (not re-validated) by ``JobResult``: results
    stored by earlier versions may lack newer fields."""
    j = get_job(s, tenant, job_id)
    if j.state != JobState.succeeded or j.result is None:
        raise HTTPException(409, f"job {job_id} is {j.state}; no result" + (f": {j.error}" if j.error else ""))
    return j.result


@router.get("/jobs/{job_id}/solutions")
def job_solutions(job_id: Uuid, tenant: Tenant, s: DB) -> list[JobSolutionOut]:
    names = FrozenRequest.of(get_job(s, tenant, job_id)).parameters
    rows = s.execute(select(JobSolution.role, Solution.id, Solution.p, Solution.objective)
                     .join(Solution, Solution.id == JobSolution.solution_id)
                     .where(JobSolution.job_id == job_id).order_by(Solution.id)).all()
    return [JobSolutionOut(role=r.role, id=r.id, p_deg=to_units(names, r.p), objective=r.objective,
                           links={"self": f"/solutions/{r.id}", "json": f"/solutions/{r.id}",
                                  "csv": f"/solutions/{r.id}.csv", "mot": f"/solutions/{r.id}/export.mot",
                                  "biomod": f"/solutions/{r.id}/model.bioMod"})
            for r in rows]
