"""Run one job: load the row, call the solver, store what comes back. Nothing else lives here.

Every converged solution is stored the moment it exists (GaitOCP.on_solution), so a job that
is redelivered after its worker died resumes from the cache: BOBYQA replays the same points
and finds them stored. A finished job is never run (or stored) twice.
"""

from __future__ import annotations

import json
import logging
import time
import traceback
from typing import Any

from celery.exceptions import SoftTimeLimitExceeded

from service.models import Job, now
from service.settings import Settings, get_settings
from service.storage import (
    cached_solutions,
    link,
    other_patients_solutions,
    session_scope,
    set_state,
    solution_at,
    store_solution,
)
from solver.bilevel.box import Box
from solver.bilevel.classical import classical
from solver.bilevel.training import start_points
from solver.bilevel.worst_case import analyse, at, gait_sweep, reach_nominal, usable
from solver.homotopy.between_patients import nearest_patient
from solver.homotopy.patient_gait import solve_preop
from solver.model.intervention import Intervention
from solver.model.parameters import to_units
from solver.model.patient import PatientModel
from solver.ocp.gait_ocp import GaitOCP, OCPOptions
from solver.ocp.solution import GaitSolution, json_safe

from .fanout import EnqueuePart, start_parts
from .switched import run_switched

log = logging.getLogger("gaitplan.worker")
MAX_ATTEMPTS = 3
"""A job whose worker dies this often (say, killed for memory each time) fails instead of looping."""
_OCPS: dict[str, GaitOCP] = {}
"""One OCP per patient model in this process (built from the compiled cache on disk)."""


class JobCancelled(Exception):
    pass


def ocp_for(model: PatientModel, threads: int = 2) -> GaitOCP:
    key = json.dumps([model.to_dict(), threads], sort_keys=True)
    if key not in _OCPS:
        if len(_OCPS) >= 8:
            _OCPS.pop(next(iter(_OCPS)))
        _OCPS[key] = GaitOCP(model, OCPOptions(threads=threads))
    return _OCPS[key]


class JobContext:
    """Progress writes (throttled), cancellation checks and the solution cache of one job."""

    def __init__(self, settings: Settings, job: Job) -> None:
        self.settings, self.url = settings, settings.db_url()
        self.job_id, self.tenant = job.id, job.tenant_id
        self.last_write = 0.0
        self.t0 = time.perf_counter()
        self.enqueue_part: EnqueuePart | None = None

    def is_cancelled(self) -> bool:
        with session_scope(self.url) as s:
            j = s.get(Job, self.job_id)
            return bool(j is None or j.cancel_requested)

    def progress(self, event: dict[str, Any]) -> None:
        t = time.perf_counter()
        if t - self.last_write >= self.settings.progress_interval_s or event.get("stage") in ("preop", "classical"):
            self.last_write = t
            set_state(self.url, self.job_id, progress={**event, "elapsed_s": round(t - self.t0, 2)})
        if event.get("stage") != "bobyqa" and self.is_cancelled():
            raise JobCancelled

    def keep(self, sol: GaitSolution, role: str = "solve") -> None:
        if not sol.success:
            return
        with session_scope(self.url) as s:
            link(s, self.job_id, store_solution(s, self.tenant, sol), role)


def run_job(job_id: str, settings: Settings | None = None, enqueue_part: EnqueuePart | None = None) -> None:
    """Run the job; a sweep with ``options.parts`` > 1 fans out through ``enqueue_part``."""
    settings = settings or get_settings()
    url = settings.db_url()
    with session_scope(url) as s:
        job = s.get(Job, job_id)
        if job is None:
            log.warning("job %s does not exist", job_id)
            return
        if job.state in ("succeeded", "failed", "cancelled"):
            return  # a redelivered message for a finished job: nothing to do, nothing stored twice
        if job.cancel_requested:
            job.state, job.finished_at = "cancelled", now()
            return
        if job.attempts >= MAX_ATTEMPTS:
            job.state, job.finished_at = "failed", now()
            job.error = f"the worker running this job was lost {job.attempts} times; not retried again"
            return
        job.state, job.attempts = "running", job.attempts + 1
        job.started_at = job.started_at or now()
        resumed = job.attempts > 1
        job.progress = {"message": "resumed after a worker was lost" if resumed else "starting"}
        s.flush()
        s.expunge(job)
    ctx = JobContext(settings, job)
    ctx.enqueue_part = enqueue_part
    try:
        result = _run(job, ctx)
    except JobCancelled:
        set_state(url, job_id, state="cancelled", progress={"message": "cancelled"})
        return
    except ValueError as e:
        set_state(url, job_id, state="failed", error=str(e))
        return
    except SoftTimeLimitExceeded:
        set_state(url, job_id, state="failed", error=f"time limit: the job ran longer than {settings.max_job_s} s "
                                                     "(GAITPLAN_MAX_JOB_S)")
        return
    except Exception as e:  # never a lost job: the reason goes into the row
        log.exception("job %s crashed", job_id)
        set_state(url, job_id, state="failed", error=f"internal error: {e!r}; {traceback.format_exc(limit=3)}")
        return
    if result.get("_fanned_out"):
        set_state(url, job_id, progress={"message": f"sweep split into {result['_fanned_out']} parts over the workers"})
        return
    result["attempts"] = job.attempts
    ok = result.get("status") == "success"
    set_state(url, job_id, state="succeeded" if ok else "failed", result=json_safe(result),
              error=None if ok else (result.get("reason") or "failed"),
              progress={"message": "done" if ok else f"failed: {result.get('reason')}",
                        "elapsed_s": round(time.perf_counter() - ctx.t0, 2)})


def _run(job: Job, ctx: JobContext) -> dict[str, Any]:
    req = job.request
    if job.type == "switched_gait":
        return run_switched(req.get("options") or {}, ctx.progress)
    model = PatientModel.from_dict(req["model"])
    ctx.progress({"stage": "build", "message": "loading the compiled gait OCP"})
    ocp = ocp_for(model, ctx.settings.solver_threads)
    with session_scope(ctx.url) as s:
        known = cached_solutions(s, ctx.tenant, ocp.solution_family, near=focus(req, model))
        pre = solution_at(s, ctx.tenant, ocp.solution_family, list(model.p()))
        known += [pre] if pre is not None else []
        # A patient nobody has solved: start from the most similar patient of this clinic.
        others = [] if known else other_patients_solutions(s, ctx.tenant, ocp.topology_family, ocp.solution_family,
                                                           list(ocp.model.theta()))
    stored = usable(ocp, known)
    hits = {"n": 0}
    ocp.on_solution = ctx.keep
    t0 = time.perf_counter()
    try:
        preop = at(stored, model.p())
        start = "stored solution"
        if preop is not None:
            hits["n"] += 1
        else:
            preop = solve_preop(ocp, progress=ctx.progress, neighbour=nearest_patient(ocp, others))
            start = preop.start
        ctx.keep(preop, "preop")
        out = _dispatch(job.type, req, ocp, preop, stored, ctx, hits)
        out["preop_start"] = start
    finally:
        ocp.on_solution = None
    out["cache_hits"] = out.get("cache_hits", 0) + hits["n"]
    out["cached_solutions_available"] = len(stored)
    out["solve_wall_s"] = time.perf_counter() - t0
    return out


def focus(req: dict[str, Any], model: PatientModel) -> list[float]:
    """Where a job works: p_nom if it has an intervention, else p_pre (the cache's nearest first)."""
    spec = req.get("intervention")
    if spec:
        return list(Intervention.from_spec(spec).nominal_internal())
    return list(model.p())


def _box(spec: dict[str, Any]) -> Box:
    return Intervention.from_spec(spec).box_internal()


def _dispatch(kind: str, req: dict[str, Any], ocp: GaitOCP, preop: GaitSolution, stored: list[GaitSolution],
              ctx: JobContext, hits: dict[str, int]) -> dict[str, Any]:
    spec, opts = req.get("intervention") or {}, req.get("options") or {}
    if kind == "preop":
        return preop.summary()
    p_nom = Intervention.from_spec(spec).nominal_internal()
    if kind == "predict":
        pred = reach_nominal(ocp, p_nom, preop, stored, ctx.progress)
        if pred.homotopy is None:
            hits["n"] += 1
        ctx.keep(pred.nominal, "nominal")
        return pred.summary()
    if kind in ("worst_case", "best_treatment") and ctx.enqueue_part is not None and opts.get("parallel", True):
        box = _box(spec)
        start = box.centre() if kind == "best_treatment" else p_nom
        pts = start_points(box, start, opts.get("starts", 1))
        if len(pts) > 1:
            pred = reach_nominal(ocp, start, preop, stored, ctx.progress)
            if pred.status != "success":
                return {"status": "failed", "reason": f"homotopy to the start failed: {pred.reason}"}
            ctx.keep(pred.nominal, "nominal")
            return start_parts(ctx.job_id, len(pts), ctx.url, ctx.enqueue_part, [{"start": list(p)} for p in pts])
    if kind in ("worst_case", "best_treatment", "classical"):
        res = analyse(ocp, _box(spec), "best_treatment" if kind == "best_treatment" else "worst_case",
                      None if kind == "best_treatment" else p_nom, spec.get("assessment", "objective"),
                      opts.get("starts", 1), preop=preop, progress=ctx.progress, cancelled=ctx.is_cancelled,
                      known=stored)
        if res.search and res.search.starts and res.search.starts[-1].reason == "cancelled":
            raise JobCancelled
        for role, sol in (("nominal", res.nominal), ("worst" if kind != "best_treatment" else "best", res.result)):
            if sol is not None:
                ctx.keep(sol, role)
        if kind == "classical":
            out = classical(ocp, _box(spec), p_nom, opts.get("samples", 0), preop=preop, training=res,
                            progress=ctx.progress)
            return out
        out = res.summary()
        out["cache_hits"] = sum(1 for e in out["evaluations"] if e["route"] == "memory")
        return out
    if kind == "sweep" and opts.get("parts", 1) > 1 and ctx.enqueue_part is not None:
        pred = reach_nominal(ocp, p_nom, preop, stored, ctx.progress)
        if pred.status != "success":
            return {"status": "failed", "reason": f"homotopy to p_nom failed: {pred.reason}"}
        ctx.keep(pred.nominal, "nominal")
        grid = opts.get("points_per_axis", 5) ** len(spec["parameters"])
        return start_parts(ctx.job_id, opts["parts"], ctx.url, ctx.enqueue_part, grid_points=grid)
    if kind == "sweep":
        sw = gait_sweep(ocp, _box(spec), opts.get("points_per_axis", 5), p_nom, spec.get("assessment", "objective"),
                        preop=preop, progress=ctx.progress, cancelled=ctx.is_cancelled, known=stored)
        if sw.status == "cancelled":
            raise JobCancelled
        for sol in sw.solutions:  # cache hits too: the job lists every grid point's solution
            ctx.keep(sol, "solve")
        out = sw.summary(lambda p: to_units(ocp.model.parameters, p))
        out["cache_hits"] = sum(1 for q in sw.points if q.route == "memory")
        return out
    raise ValueError(f"type: unknown job type {kind!r}")
