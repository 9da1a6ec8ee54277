"""A job's report input from the database: its row and the solutions it stored, by role."""

from __future__ import annotations

import logging

from sqlalchemy import select
from sqlalchemy.orm import Session

from solver.model.parameters import to_units
from solver.ocp.solution import GaitSolution

from ..job_request import FrozenRequest
from ..models import Job, JobSolution, Solution
from .content import OUTCOME_LABELS, ReportInput

log = logging.getLogger("gaitplan.reports")


def job_solution_rows(s: Session, job_id: str) -> list[tuple[str, Solution]]:
    return [(role, sol) for role, sol in s.execute(
        select(JobSolution.role, Solution).join(Solution, Solution.id == JobSolution.solution_id)
        .where(JobSolution.job_id == job_id).order_by(Solution.id)).all()]


def _near(sol: Solution, names: list[str], p_units: list[float] | None) -> bool:
    """Whether the stored solution is at p given in the parameters' units (as results give it)."""
    return p_units is not None and all(abs(a - b) < 1e-5 for a, b in
                                       zip(to_units(names, sol.p), p_units, strict=True))


def _nominal(job: Job) -> list[float] | None:
    plan = FrozenRequest.of(job).plan()
    return list(plan.p_nominal) if plan else None


def _sweep_outcomes(job: Job, rows: list[tuple[str, Solution]], outcomes: dict[str, GaitSolution]) -> None:
    """A sweep's plan and worst point are grid points: their solutions are among the job's solves."""
    names = FrozenRequest.of(job).parameters
    want = {"worst": ((job.result or {}).get("worst") or {}).get("p"), "nominal": _nominal(job)}
    for role, p in want.items():
        hit = next((sol for _, sol in rows if _near(sol, names, p)), None)
        if role not in outcomes and hit is not None:
            outcomes[role] = GaitSolution.from_json(hit.data)


def report_input(s: Session, job: Job) -> ReportInput:
    rows, req = job_solution_rows(s, job.id), FrozenRequest.of(job)
    p_nom, names = _nominal(job), req.parameters
    outcomes = {role: GaitSolution.from_json(sol.data) for role, sol in rows
                if role in OUTCOME_LABELS and (role != "nominal" or _near(sol, names, p_nom))}
    if job.type == "sweep" and job.state == "succeeded":
        _sweep_outcomes(job, rows, outcomes)
    left_out = ""
    try:
        measured = req.measured()
    except ValueError as e:  # a gait stored before a check it fails: the report goes without it, and says so
        log.warning("job %s: its measured gait is left out of the report: %s", job.id, e)
        measured, left_out = None, str(e)[:300]
    return ReportInput(
        job_id=job.id, type=job.type, state=job.state, patient_id=job.patient_id, model=req.model,
        intervention=req.intervention, result=job.result if job.state == "succeeded" else job.progress,
        error=job.error, finished_at=job.finished_at.strftime("%Y-%m-%d %H:%M UTC") if job.finished_at else None,
        outcomes=outcomes,
        solutions=[{"id": sol.id, "role": role, "p_deg": to_units(names, sol.p)} for role, sol in rows],
        exam=req.exam, measured=measured, calibrated_to=req.calibrated_to, measured_left_out=left_out,
        measured_not_fitted=req.gait is None and req.calibrated_to is None and req.shown_gait is not None,
    )
