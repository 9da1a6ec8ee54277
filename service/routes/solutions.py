"""Solutions by id: JSON, CSV, the OpenSim motion (.mot) and the .bioMod files the solve used."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Response
from sqlalchemy import select

from solver.export.opensim_mot import to_mot
from solver.model.biomod import biomod
from solver.model.patient import PatientModel
from solver.ocp.solution import GaitSolution

from ..auth import DB, Tenant
from ..error_words import first_line
from ..exports import solution_csv
from ..job_request import FrozenRequest, UnreadableRequest
from ..json_body import JsonTextRoute
from ..models import Job, JobSolution, Solution
from ..params import Phase, SolutionId

router = APIRouter(tags=["solutions"], route_class=JsonTextRoute)


def get_solution(s: DB, tenant: str, solution_id: int) -> Solution:
    row = s.get(Solution, solution_id)
    if row is None or row.tenant_id != tenant:
        raise HTTPException(404, f"solution {solution_id} not found")
    return row


def model_of(s: DB, row: Solution) -> PatientModel:
    """The patient model a solution was solved for, with its p: from the job that stored it."""
    job = s.scalar(select(Job).join(JobSolution, JobSolution.job_id == Job.id)
                   .where(JobSolution.solution_id == row.id, Job.tenant_id == row.tenant_id).limit(1))
    if job is None:
        raise HTTPException(404, f"solution {row.id}: no job of this tenant stored it")
    try:
        return FrozenRequest.of(job).patient().with_p(row.p)
    except UnreadableRequest:
        raise
    except ValueError as e:
        raise HTTPException(409, f"solution {row.id}: its job's patient model is no longer valid: "
                                 f"{first_line(e)}") from None


def attachment(body: str, media: str, filename: str) -> Response:
    return Response(body, media_type=media, headers={"Content-Disposition": f'attachment; filename="{filename}"'})


@router.get("/solutions/{solution_id}.csv")
def solution_csv_file(solution_id: SolutionId, tenant: Tenant, s: DB) -> Response:
    """One row per shooting node: time, phase, stance foot, x (7.15), u, λ (7.20), passive torques."""
    sol = GaitSolution.from_json(get_solution(s, tenant, solution_id).data)
    return attachment(solution_csv(sol), "text/csv", f"solution-{solution_id}.csv")


@router.get("/solutions/{solution_id}/export.mot")
def solution_mot(solution_id: SolutionId, tenant: Tenant, s: DB) -> Response:
    """The gait cycle as an OpenSim motion (gait2392 coordinate names, degrees)."""
    sol = GaitSolution.from_json(get_solution(s, tenant, solution_id).data)
    return attachment(to_mot(sol, f"gaitplan-solution-{solution_id}"), "text/plain", f"solution-{solution_id}.mot")


@router.get("/solutions/{solution_id}/model.bioMod")
def solution_biomod(solution_id: SolutionId, tenant: Tenant, s: DB, phase: Phase = 1) -> Response:
    """The bioMod of phase 1 (right foot on the ground) or 2 (left foot), as the solve used it."""
    model = model_of(s, get_solution(s, tenant, solution_id))
    return attachment(biomod(model, ("right", "left")[phase - 1]), "text/plain",
                      f"solution-{solution_id}-phase{phase}.bioMod")


@router.get("/solutions/{solution_id}")
def solution_json(solution_id: SolutionId, tenant: Tenant, s: DB) -> Response:
    return Response(get_solution(s, tenant, solution_id).data, media_type="application/json")
