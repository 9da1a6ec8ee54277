"""Jobs: POST → 202 + Location, poll GET, DELETE cancels; results and every solution as JSON/CSV."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Any

from fastapi import APIRouter, Header, HTTPException, Request
from fastapi.responses import JSONResponse
from sqlalchemy import func, select

from solver.bilevel.training import n_starts
from solver.model.parameters import to_units

from ..auth import DB, Tenant
from ..models import Job, JobSolution, Solution, now
from ..models import Tenant as TenantRow
from ..params import JobState, Limit, Uuid
from ..schemas import JobCreate, JobOut, JobType, SolutionLink
from ..storage import request_hash
from ..validation import unprocessable
from .patients import get_intervention, get_patient

router = APIRouter(tags=["jobs"])
FINAL = ("succeeded", "failed", "cancelled")


def job_out(j: Job) -> JobOut:
    def utc(t: dt.datetime | None) -> dt.datetime | None:
        return t.replace(tzinfo=dt.UTC) if t is not None and t.tzinfo is None else t

    def span(a: dt.datetime | None, b: dt.datetime | None) -> float | None:
        a, b = utc(a), utc(b)
        return (b - a).total_seconds() if a and b else None

    end = j.finished_at or (now() if j.started_at else None)
    links = {"self": f"/jobs/{j.id}", "report": f"/jobs/{j.id}/report"}
    if j.state == "succeeded":
        links |= {"result": f"/jobs/{j.id}/result", "solutions": f"/jobs/{j.id}/solutions",
                  "export_zip": f"/jobs/{j.id}/export.zip"}
    return JobOut(
        id=j.id, type=j.type, state=j.state, patient_id=j.patient_id, intervention_id=j.intervention_id,
        progress=j.progress or {}, error=j.error, attempts=j.attempts, created_at=j.created_at,
        started_at=j.started_at, finished_at=j.finished_at,
        timings={"queued_s": span(j.created_at, j.started_at), "running_s": span(j.started_at, end),
                 "total_s": span(j.created_at, j.finished_at)},
        links=links,
    )


def get_job(s: DB, tenant: str, job_id: str) -> Job:
    j = s.get(Job, job_id)
    if j is None or j.tenant_id != tenant:
        raise HTTPException(404, f"job {job_id!r} not found")
    return j


def check_limits(s: DB, tenant: str, settings: Any, body: JobCreate, spec: dict[str, Any] | None) -> None:
    """The tenant's limits: grid points per sweep and BOBYQA starts (422), active jobs (429)."""
    lim = settings.limits((s.get(TenantRow, tenant) or TenantRow(limits=None)).limits)
    dim = len(spec["parameters"]) if spec else 0
    if body.type == JobType.sweep and body.options.points_per_axis ** dim > lim["max_sweep_points"]:
        unprocessable((),
                      f"options.points_per_axis: {body.options.points_per_axis}^{dim} grid points exceed this "
                      f"clinic's limit max_sweep_points = {lim['max_sweep_points']}")
    if body.type in (JobType.worst_case, JobType.best_treatment):
        try:
            k = n_starts(dim, body.options.starts)
        except ValueError as e:
            unprocessable((), f"options.{e}")
        if k > lim["max_starts"]:
            unprocessable((), f"options.starts: {k} starts exceed this clinic's limit "
                                                 f"max_starts = {lim['max_starts']}")
    active = s.scalar(select(func.count()).select_from(Job).where(
        Job.tenant_id == tenant, Job.state.in_(("queued", "running"))))
    if active >= lim["max_active_jobs"]:
        raise HTTPException(429, f"{active} jobs are queued or running; this clinic's limit is max_active_jobs = "
                                 f"{lim['max_active_jobs']}: retry when one has finished", {"Retry-After": "30"})


@router.post("/jobs", status_code=202, response_model=JobOut)
def submit(body: JobCreate, request: Request, tenant: Tenant, s: DB,
           idempotency_key: Annotated[str | None, Header(max_length=200)] = None) -> JSONResponse:
    digest = request_hash(body.model_dump(mode="json"))
    if idempotency_key:
        old = s.scalar(select(Job).where(Job.tenant_id == tenant, Job.idempotency_key == idempotency_key))
        if old is not None:
            if old.request_hash != digest:
                unprocessable(("Idempotency-Key",),
                              "Idempotency-Key: already used for a different request body")
            return JSONResponse(job_out(old).model_dump(mode="json"), 202, {"Location": f"/jobs/{old.id}"})
    p = get_patient(s, tenant, body.patient_id)
    model, spec = dict(p.model), None
    if body.type not in (JobType.preop, JobType.switched_gait):
        if body.intervention_id is None:
            unprocessable(("intervention_id",), f"intervention_id: a {body.type.value} job needs an intervention")
        spec = get_intervention(s, tenant, body.patient_id, body.intervention_id).spec
        model["parameters"] = spec["parameters"]
    check_limits(s, tenant, request.app.state.settings, body, spec)
    j = Job(id=str(uuid.uuid4()), tenant_id=tenant, type=body.type.value, patient_id=body.patient_id,
            intervention_id=body.intervention_id, state="queued",
            request={"model": model, "intervention": spec, "options": body.options.model_dump(mode="json")},
            progress={"message": "queued"}, idempotency_key=idempotency_key, request_hash=digest)
    s.add(j)
    s.commit()
    try:
        request.app.state.enqueue(j.id)
    except Exception as e:  # the broker is down: the job is not silently left queued
        j.state, j.error, j.finished_at = "failed", f"could not reach the job queue: {e}", now()
        s.commit()
        raise HTTPException(503, f"job queue unavailable: {e}") from None
    return JSONResponse(job_out(j).model_dump(mode="json"), 202, {"Location": f"/jobs/{j.id}"})


@router.get("/jobs", response_model=list[JobOut])
def list_jobs(tenant: Tenant, s: DB, state: JobState = None, limit: Limit = 100) -> list[JobOut]:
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
    BOBYQA evaluation or sweep point). Finished: unchanged."""
    j = get_job(s, tenant, job_id)
    if j.state not in FINAL:
        j.cancel_requested = True
        if j.state == "queued":
            j.state, j.finished_at = "cancelled", now()
            j.progress = {**(j.progress or {}), "message": "cancelled before it started"}
        s.commit()
    return job_out(j)


@router.get("/jobs/{job_id}/result")
def job_result(job_id: Uuid, tenant: Tenant, s: DB) -> dict[str, Any]:
    j = get_job(s, tenant, job_id)
    if j.state != "succeeded" or j.result is None:
        raise HTTPException(409, f"job {job_id} is {j.state}; no result" + (f": {j.error}" if j.error else ""))
    return j.result


@router.get("/jobs/{job_id}/solutions")
def job_solutions(job_id: Uuid, tenant: Tenant, s: DB) -> list[dict[str, Any]]:
    names = (get_job(s, tenant, job_id).request.get("model") or {}).get("parameters", [])
    rows = s.execute(select(JobSolution.role, Solution.id, Solution.p, Solution.objective)
                     .join(Solution, Solution.id == JobSolution.solution_id)
                     .where(JobSolution.job_id == job_id).order_by(Solution.id)).all()
    return [{"role": r.role, "id": r.id, "p_deg": to_units(names, r.p), "objective": r.objective,
             "links": {"self": f"/solutions/{r.id}", "json": f"/solutions/{r.id}", "csv": f"/solutions/{r.id}.csv",
                       "mot": f"/solutions/{r.id}/export.mot", "biomod": f"/solutions/{r.id}/model.bioMod"}}
            for r in rows]
