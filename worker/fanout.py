"""Jobs fanned out over workers: a sweep's grid in K contiguous parts, a multi-start worst case
(or best treatment) one BOBYQA start per part.

The parent task solves g(p_pre) and g(p_nom) (stored in the cache), writes the job_parts rows
and enqueues one task per part. Each part works from the cached solutions, stores its answer,
and the part that finishes last assembles the job's result — decided by a conditional UPDATE
on the job row, so it is written once even if two parts finish together. No Celery result
backend is needed: the database is the join.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from sqlalchemy import select, update

from service.models import Job, JobPart, now
from service.settings import Settings, get_settings
from service.storage import cached_solutions, session_scope, solution_at
from solver.bilevel.assessment import assessment_for
from solver.bilevel.box import Box
from solver.bilevel.solved_points import SolvedPoints
from solver.bilevel.sweep import sweep
from solver.bilevel.worst_case import analyse, usable
from solver.homotopy.continuation import MAX_STEP_DEG
from solver.model.patient import PatientModel
from solver.ocp.solution import json_safe

EnqueuePart = Callable[[str, int], None]


def start_parts(job_id: str, parts: int, url: str, enqueue_part: EnqueuePart,
                inputs: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """Create the parts (once) and enqueue those not started: a redelivered parent does not
    start a part twice (a running part's own message is redelivered if its worker dies)."""
    with session_scope(url) as s:
        for k in range(parts):
            if s.get(JobPart, (job_id, k)) is None:
                s.add(JobPart(job_id=job_id, part=k, parts=parts, state="queued",
                              result={"input": inputs[k]} if inputs else None))
        s.flush()
        waiting = list(s.scalars(select(JobPart.part).where(JobPart.job_id == job_id, JobPart.state == "queued")))
    for k in waiting:
        enqueue_part(job_id, k)
    return {"_fanned_out": parts}


def run_part(job_id: str, k: int, settings: Settings | None = None) -> None:
    from .runner import JobCancelled, JobContext, focus, ocp_for

    settings = settings or get_settings()
    url = settings.db_url()
    with session_scope(url) as s:
        job, part = s.get(Job, job_id), s.get(JobPart, (job_id, k))
        if job is None or part is None or part.state in ("succeeded", "failed", "cancelled"):
            return
        if job.state in ("succeeded", "failed", "cancelled"):
            return
        part.state, part.attempts = "running", part.attempts + 1
        s.flush()
        s.expunge(job)
        parts = part.parts
        given = (part.result or {}).get("input")
    ctx = JobContext(settings, job)
    spec, opts = job.request["intervention"], job.request.get("options") or {}
    model = PatientModel.from_dict(job.request["model"])
    state, result = "failed", {}
    try:
        ocp = ocp_for(model, settings.solver_threads)
        if job.type in ("worst_case", "best_treatment"):
            state, result = _start_part(job, ctx, ocp, model, spec, given, k, parts)
            raise _Done
        with session_scope(url) as s:
            known = usable(ocp, cached_solutions(s, ctx.tenant, ocp.solution_family,
                                                    near=focus(job.request, model)))
        box_deg = spec["box_deg"]
        box = Box(tuple(lo for lo, _ in box_deg), tuple(hi for _, hi in box_deg)).map(math.radians)
        points = SolvedPoints(ocp, known, math.radians(MAX_STEP_DEG))
        ocp.on_solution = ctx.keep
        try:
            res = sweep(points, assessment_for(model, spec.get("assessment", "objective")), box,
                        opts.get("points_per_axis", 5), cancelled=ctx.is_cancelled, part=(k, parts),
                        progress=lambda e: ctx.progress({**e, "message": f"part {k + 1}/{parts}: {e['message']}"}))
        finally:
            ocp.on_solution = None
        for sol in res.solutions:  # cache hits too: the job lists every grid point's solution
            ctx.keep(sol, "solve")
        state = {"success": "succeeded", "cancelled": "cancelled"}.get(res.status, "failed")
        result = res.summary(lambda p: [math.degrees(v) for v in p])
    except _Done:
        pass
    except JobCancelled:
        state = "cancelled"
    except Exception as e:  # the part's failure fails the job, with the reason
        result = {"status": "failed", "reason": f"part {k + 1}/{parts}: {e!r}"}
    with session_scope(url) as s:
        p = s.get(JobPart, (job_id, k))
        p.state, p.result, p.finished_at = state, json_safe(result), now()
    join(job_id, url)


class _Done(Exception):
    pass


def _start_part(job: Job, ctx: Any, ocp: Any, model: PatientModel, spec: dict[str, Any], given: dict[str, Any],
                k: int, parts: int) -> tuple[str, dict[str, Any]]:
    """BOBYQA from this part's start, everything else from the cache (no solve is repeated)."""
    from .runner import focus

    with session_scope(ctx.url) as s:
        known = usable(ocp, cached_solutions(s, ctx.tenant, ocp.solution_family,
                                                    near=focus(job.request, model)))
        pre = solution_at(s, ctx.tenant, ocp.solution_family, list(model.p()))
    known += usable(ocp, [pre] if pre is not None else [])
    box = Box(tuple(lo for lo, _ in spec["box_deg"]), tuple(hi for _, hi in spec["box_deg"])).map(math.radians)
    nominal = None if job.type == "best_treatment" else tuple(math.radians(v) for v in spec["p_nominal_deg"])
    ocp.on_solution = ctx.keep
    try:
        res = analyse(ocp, box, job.type, nominal, spec.get("assessment", "objective"), [tuple(given["start"])],
                      progress=lambda e: ctx.progress({**e, "message": f"start {k + 1}/{parts}: {e['message']}"}),
                      cancelled=ctx.is_cancelled, known=known)
    finally:
        ocp.on_solution = None
    if res.search and res.search.starts and res.search.starts[-1].reason == "cancelled":
        return "cancelled", {}
    for role, sol in (("worst" if job.type == "worst_case" else "best", res.result),):
        if sol is not None:
            ctx.keep(sol, role)
    return ("succeeded" if res.status == "success" else "failed"), res.summary()


def _join_analysis(kind: str, parts: list[JobPart]) -> dict[str, Any]:
    """The best of the starts, whether they agree, and every evaluation of every start."""
    key = "worst" if kind == "worst_case" else "best"
    runs = [p.result or {} for p in parts]
    ok = [r for r in runs if r.get("status") == "success"]
    if not ok:
        return {"status": "failed", "reason": "; ".join(r.get("reason", "") for r in runs)}
    higher = ok[0]["assessment"]["worse"] == "higher"
    maximise = higher if kind == "worst_case" else not higher
    best = dict((max if maximise else min)(ok, key=lambda r: r[f"phi_{key}"]))
    scale = max(abs(best[f"phi_{key}"]), 1e-12)
    best["starts"] = [st for r in runs for st in r.get("starts", [])]
    best["starts_agree"] = len(ok) == len(runs) and all(
        abs(r[f"phi_{key}"] - best[f"phi_{key}"]) <= 1e-3 * scale for r in ok)
    best["evaluations"] = [e for r in runs for e in r.get("evaluations", [])]
    for field in ("lower_level_solves", "upper_level_evaluations", "approach_solves"):
        best[field] = sum(r.get(field, 0) for r in runs)
    best["cache_hits"] = sum(1 for e in best["evaluations"] if e.get("route") == "memory")
    best["parts"] = len(parts)
    best["parts_wall_s"] = [r.get("wall_s") for r in runs]
    if len(ok) < len(runs):
        best["status"], best["reason"] = "failed", "; ".join(r.get("reason", "") for r in runs if r not in ok)
    return best


def _join_sweep(parts: list[JobPart]) -> dict[str, Any]:
    """Every part's points in grid order, and the worst of them."""
    points = [q for p in parts for q in (p.result or {}).get("points", [])]
    failed = [p for p in parts if p.state == "failed"]
    first = parts[0].result or {}
    ok = [q for q in points if q["status"] == "success"]
    higher = (first.get("assessment") or {}).get("worse", "higher") == "higher"
    worst = (max if higher else min)(ok, key=lambda q: q["value"]) if ok else None
    return {
        "status": "success" if not failed else "failed",
        "reason": "; ".join((p.result or {}).get("reason", "") for p in failed),
        "assessment": first.get("assessment"), "points_per_axis": first.get("points_per_axis"),
        "parts": len(parts), "points": points,
        "worst": {"p": worst["p"], "value": worst["value"]} if worst else None,
        "cache_hits": sum(1 for q in points if q.get("route") == "memory"),
        "parts_wall_s": [(p.result or {}).get("wall_s") for p in parts],
    }


def join(job_id: str, url: str) -> None:
    """If every part is finished, write the job's result (once: the UPDATE is conditional)."""
    with session_scope(url) as s:
        parts = list(s.scalars(select(JobPart).where(JobPart.job_id == job_id).order_by(JobPart.part)))
        if not parts or any(p.state in ("queued", "running") for p in parts):
            return
        job = s.get(Job, job_id)
        analysis = job is not None and job.type in ("worst_case", "best_treatment")
        result = _join_analysis(job.type, parts) if analysis else _join_sweep(parts)
        if any(p.state == "cancelled" for p in parts):
            final: dict[str, Any] = {"state": "cancelled", "progress": {"message": "cancelled"}}
        elif result["status"] != "success":
            final = {"state": "failed", "error": result.get("reason") or "a part failed", "result": json_safe(result)}
        else:
            done = (f"{len(parts)} BOBYQA starts" if analysis
                    else f"{len(result['points'])} points in {len(parts)} parts")
            final = {"state": "succeeded", "result": json_safe(result), "progress": {"message": f"done: {done}"}}
        s.execute(update(Job).where(Job.id == job_id, Job.state == "running").values(**final, finished_at=now()))
