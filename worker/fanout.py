"""Jobs fanned out over workers: a sweep's grid over K parts, a multi-start worst case (or best
treatment) one start of the upper level per part.

The parent task solves g(p_pre) and g(p_nom) (stored in the cache), writes the job_parts rows
(and for a sweep one sweep_points row per grid point) and enqueues one task per part. A sweep's
parts walk their segments of the grid forward and then the others' from their ends
(solver.bilevel.sweep.walk), claiming each point by a conditional UPDATE, so the parts share the
grid by speed and no point is solved twice; each answer is stored in its row as it is found.
The part that finishes last assembles the job's result — decided by a conditional UPDATE on
the job row, so it is written once even if two parts finish together. No Celery result
backend is needed: the database is the join.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import cast

from celery.exceptions import SoftTimeLimitExceeded
from sqlalchemy import select, update

from service import lifecycle
from service.job_results import AnalysisResult, Failed, FannedOut, PartInput, SweepJobResult, stored_as
from service.job_types import JOB_TYPES, AnalysisOptions, JobType, SweepOptions
from service.lifecycle import JobState, Lease, Unit
from service.models import GridPoint, Job, JobPart
from service.settings import Settings, get_settings
from service.storage import rowcount, session_scope
from solver.bilevel.assessment import assessment_for
from solver.bilevel.solved_points import SolvedPoints
from solver.bilevel.starts import join_starts
from solver.bilevel.sweep import SweepResult, in_units, sweep
from solver.bilevel.worst_case import analyse, analysis_sensitivity, at, best_treatment_start
from solver.model.intervention import Intervention
from solver.model.parameters import to_units
from solver.model.patient import PatientModel
from solver.ocp.gait_ocp import GaitOCP
from solver.ocp.solution import json_safe
from solver.summaries import SweepPoint, SweepSummary

from .context import EnqueuePart, JobCancelled, JobContext, OverTimeLimit, named_exception, ocp_for

PartResult = AnalysisResult | SweepSummary | Failed
"""What a part stores in its row: its start's analysis, its share of the sweep, or why it failed."""


def start_parts(job_id: str, parts: int, url: str, enqueue_part: EnqueuePart,
                inputs: list[PartInput] | None = None, grid_points: int = 0) -> FannedOut:
    """Create the parts (and a sweep's ``grid_points`` rows) once and enqueue the parts not
    started: a redelivered parent does not start a part twice (a running part's own message is
    redelivered if its worker dies)."""
    with session_scope(url) as s:
        for k in range(parts):
            if s.get(JobPart, (job_id, k)) is None:
                s.add(lifecycle.new_part(job_id, k, parts, inputs[k] if inputs else None))
        for i in range(grid_points):
            if s.get(GridPoint, (job_id, i)) is None:
                s.add(GridPoint(job_id=job_id, point=i, state="open"))
        s.flush()
        waiting = list(s.scalars(select(JobPart.part).where(JobPart.job_id == job_id,
                                                            JobPart.state == JobState.queued)))
    for k in waiting:
        enqueue_part(job_id, k)
    return {"fanned_out": parts}


def run_part(job_id: str, k: int, settings: Settings | None = None) -> None:
    """Part ``k`` of a fanned-out job, under its own lease (service/lifecycle.py)."""
    settings = settings or get_settings()
    url, unit = settings.db_url(), Unit(job_id, k)
    got = lifecycle.start(url, unit, settings.lease_s)
    if not isinstance(got, lifecycle.Started):
        if got.join:
            join(job_id, url)
        return
    with Lease(url, unit, settings.lease_s) as lease:
        try:
            state, result = _part(got, k, settings, lease)
        except lifecycle.LeaseLost:
            return  # the part was queued again and taken over: its new holder finishes it
        if not lifecycle.finish(url, unit, state, result=result):
            return
    join(job_id, url)


def _part(got: lifecycle.Started, k: int, settings: Settings,
          lease: lifecycle.Lease) -> tuple[JobState, PartResult | None]:
    job, parts, url = got.job, got.parts, settings.db_url()
    try:
        ctx = JobContext(settings, job)
        ctx.lease = lease
        plan, model = ctx.request.plan(), ctx.request.patient()
        assert plan is not None, "a fanned-out job has an intervention"
    except Exception as e:  # a row damaged outside the service: the part fails, never left running
        return JobState.failed, {"status": "failed", "reason": f"part {k + 1}/{parts}: {named_exception(e)}"}
    try:
        ocp = ocp_for(model, settings.solver_threads)
        if JOB_TYPES[JobType(job.type)].fans_out == "starts":
            opts = ctx.request.options_for(job.type)
            assert isinstance(opts, AnalysisOptions)
            assert got.given is not None, "a part of a multi-start search is given its start"
            return _start_part(job, ctx, ocp, model, plan, opts, got.given, k, parts)
        sweep_opts = ctx.request.options_for(job.type)
        assert isinstance(sweep_opts, SweepOptions)
        known = ctx.stored_gaits(ocp, model)
        box = plan.box_internal()
        points = SolvedPoints(ocp, known, 1.0)
        ocp.on_solution = ctx.keep
        try:
            res = sweep(points, assessment_for(model, plan.assessment), box,
                        sweep_opts.points_per_axis, cancelled=ctx.is_cancelled, part=(k, parts),
                        claim=lambda i: claim(url, job.id, i, k),
                        on_point=lambda q: answer(url, job.id, q, model.parameters),
                        progress=lambda e: ctx.progress({**e, "message": f"part {k + 1}/{parts}: {e['message']}"}))
        finally:
            ocp.on_solution = None
        for sol in res.solutions:  # cache hits too: the job lists every grid point's solution
            ctx.keep(sol, "solve")
        if (pre := at(known, model.p())) is not None:  # the parent solved g(p_pre)
            res.phi_preop = assessment_for(model, plan.assessment).value(pre)
        state = {"success": JobState.succeeded, "cancelled": JobState.cancelled}.get(res.status, JobState.failed)
        return state, res.summary(_units(model.parameters))
    except JobCancelled:
        if lease.lost.is_set():
            raise lifecycle.LeaseLost from None
        return JobState.cancelled, None
    except lifecycle.LeaseLost:
        raise
    except (OverTimeLimit, SoftTimeLimitExceeded):
        return JobState.failed, {"status": "failed", "reason": f"part {k + 1}/{parts}: "
                                 f"time limit of {settings.max_job_s} s (GAITPLAN_MAX_JOB_S)"}
    except Exception as e:  # the part's failure fails the job, with the reason
        return JobState.failed, {"status": "failed", "reason": f"part {k + 1}/{parts}: {named_exception(e)}"}


def _units(names: tuple[str, ...]) -> Callable[[list[float]], list[float]]:
    """p (solver units) in its parameters' units, degrees for angles, for the stored result."""
    return functools.partial(to_units, names)


def claim(url: str, job_id: str, point: int, part: int) -> bool:
    """May ``part`` solve grid ``point``? Yes if nobody had claimed it, or this part had (it is
    then a redelivered part, whose solved points come back from the cache)."""
    with session_scope(url) as s:
        got = rowcount(s.execute(update(GridPoint).where(
            GridPoint.job_id == job_id, GridPoint.point == point, GridPoint.part.is_(None),
        ).values(part=part, state="claimed")))
        if got == 1:
            return True
        row = s.get(GridPoint, (job_id, point))
        return row is not None and row.part == part


def answer(url: str, job_id: str, q: SweepPoint, names: tuple[str, ...]) -> None:
    with session_scope(url) as s:
        s.execute(update(GridPoint).where(GridPoint.job_id == job_id, GridPoint.point == q["index"]).values(
            state="done", result=json_safe(in_units(q, _units(names)))))


def _start_part(job: Job, ctx: JobContext, ocp: GaitOCP, model: PatientModel, plan: Intervention,
                opts: AnalysisOptions, given: PartInput, k: int, parts: int) -> tuple[JobState, PartResult | None]:
    """The upper level (``opts.method``) from this part's start, everything else from the cache (no
    solve is repeated)."""
    known = ctx.stored_gaits(ocp, model)
    box = plan.box_internal()
    nominal = (best_treatment_start(box, plan.nominal_internal()) if job.type == "best_treatment"
               else plan.nominal_internal())
    ocp.on_solution = ctx.keep
    try:
        res = analyse(ocp, box, job.type, nominal, plan.assessment, [tuple(given["start"])],
                      progress=lambda e: ctx.progress({**e, "message": f"start {k + 1}/{parts}: {e['message']}"}),
                      cancelled=ctx.is_cancelled, known=known,
                      method=opts.method)
    finally:
        ocp.on_solution = None
    if res.search and res.search.starts and res.search.starts[-1]["reason"] == "cancelled":
        return JobState.cancelled, None
    if res.result is not None:
        ctx.keep(res.result, "worst" if job.type == "worst_case" else "best")
    out = AnalysisResult(**res.summary())
    out.update(analysis_sensitivity(ocp, res))
    return (JobState.succeeded if res.status == "success" else JobState.failed), out


def _join_analysis(kind: str, parts: list[JobPart]) -> AnalysisResult | Failed:
    """The best of the starts, whether they agree, and every evaluation of every start."""
    runs = [stored_as(AnalysisResult, p.result) for p in parts]
    done = [r.get("status") == "success" for r in runs]
    if not any(done):
        return {"status": "failed", "reason": "; ".join(r.get("reason", "") for r in runs)}
    ok = [r for r, d in zip(runs, done, strict=True) if d]
    higher = ok[0]["assessment"]["worse"] == "higher"
    maximise = higher if kind == "worst_case" else not higher

    def phi(r: AnalysisResult) -> float:
        return r["phi_worst"] if kind == "worst_case" else r["phi_best"]

    i, agree = join_starts([phi(r) if d else math.nan for r, d in zip(runs, done, strict=True)], done, maximise)
    best = AnalysisResult(**runs[i])
    best["starts"] = [st for r in runs for st in r.get("starts", [])]
    best["starts_agree"] = agree
    best["evaluations"] = [e for r in runs for e in r.get("evaluations", [])]
    best["lower_level_solves"] = sum(r.get("lower_level_solves", 0) for r in runs)
    best["lower_level_failures"] = sum(r.get("lower_level_failures", 0) for r in runs)
    best["upper_level_evaluations"] = sum(r.get("upper_level_evaluations", 0) for r in runs)
    best["approach_solves"] = sum(r.get("approach_solves", 0) for r in runs)
    best["cache_hits"] = sum(1 for e in best["evaluations"] if e.get("route") == "memory")
    best["parts"] = len(parts)
    best["parts_wall_s"] = [r.get("wall_s") for r in runs]
    if failed := [r.get("reason", "") for r, d in zip(runs, done, strict=True) if not d]:
        best["status"], best["reason"] = "failed", "; ".join(failed)
    return best


def _join_sweep(parts: list[JobPart], grid: list[GridPoint]) -> SweepJobResult:
    """Every grid point's answer in grid order (from its row), and the worst of them: the
    solver's SweepResult of the points the parts solved (their p already in user units)."""
    points = [cast(SweepPoint, g.result) for g in grid if g.state == "done" and g.result]
    missing = [g.point for g in grid if g.state != "done"]
    failed = [p for p in parts if p.state == JobState.failed]
    first = stored_as(SweepJobResult, parts[0].result)
    reasons = [(p.result or {}).get("reason", "") for p in failed]
    if missing and not failed:
        reasons.append(f"grid points {missing} were not solved")
    walls = [(p.result or {}).get("wall_s") for p in parts]
    joined = SweepResult(
        status="success" if not reasons else "failed", reason="; ".join(reasons),
        assessment=first.get("assessment") or {"worse": "higher"}, points_per_axis=first.get("points_per_axis", 0),
        points=points, solutions=[], wall_s=max((w for w in walls if w is not None), default=0.0),
        phi_preop=math.nan if first.get("phi_preop") is None else first["phi_preop"])
    out = SweepJobResult(**joined.summary())
    out |= {
        "parts": len(parts), "cache_hits": sum(1 for q in points if q["route"] == "memory"), "parts_wall_s": walls,
        "parts_points": [sum(1 for g in grid if g.part == p.part and g.state == "done") for p in parts],
    }
    return out


def join(job_id: str, url: str) -> None:
    """If every part is finished, write the job's result (once: the UPDATE is conditional)."""
    with session_scope(url) as s:
        parts = list(s.scalars(select(JobPart).where(JobPart.job_id == job_id).order_by(JobPart.part)))
        if not parts or any(p.state in lifecycle.ACTIVE for p in parts):
            return
        job = s.get(Job, job_id)
        analysis = job is not None and JOB_TYPES[JobType(job.type)].fans_out == "starts"
        result: AnalysisResult | SweepJobResult | Failed
        if job is not None and analysis:
            result = _join_analysis(job.type, parts)
            done = f"{len(parts)} upper-level starts"
        else:
            grid = list(s.scalars(select(GridPoint).where(GridPoint.job_id == job_id).order_by(GridPoint.point)))
            result = _join_sweep(parts, grid)
            done = f"{len(result['points'])} points in {len(parts)} parts"
        if any(p.state == JobState.cancelled for p in parts):
            lifecycle.join_write(s, job_id, JobState.cancelled, {"progress": {"message": "cancelled"}})
        elif result["status"] != "success":
            lifecycle.join_write(s, job_id, JobState.failed, {
                "error": result.get("reason") or "a part failed", "result": json_safe(result),
                "progress": {"message": f"failed: {result.get('reason') or 'a part failed'}"}})
        else:
            lifecycle.join_write(s, job_id, JobState.succeeded,
                                 {"result": json_safe(result), "progress": {"message": f"done: {done}"}})
