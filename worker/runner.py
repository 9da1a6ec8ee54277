"""Run one job: load the row, call the solver, store what comes back. Nothing else lives here.

Every converged solution is stored the moment it exists (GaitOCP.on_solution), so a job that
is redelivered after its worker died resumes from the cache: BOBYQA replays the same points
and finds them stored. A finished job is never run (or stored) twice.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from celery.exceptions import SoftTimeLimitExceeded

from service import lifecycle
from service.job_results import (
    AnalysisResult,
    CalibrateResult,
    ClassicalResult,
    Failed,
    FannedOut,
    JobResult,
    PartInput,
    PredictResult,
    PreopResult,
    SweepJobResult,
)
from service.job_types import (
    JOB_TYPES,
    AnalysisOptions,
    CalibrateOptions,
    ClassicalOptions,
    JobType,
    Options,
    SweepOptions,
    SwitchedOptions,
)
from service.lifecycle import JobState, Lease, Unit
from service.models import Job
from service.settings import Settings, get_settings
from service.storage import other_patients_solutions, session_scope
from solver.bilevel.box import Box
from solver.bilevel.classical import classical
from solver.bilevel.gradient import Method
from solver.bilevel.starts import Starts, start_points
from solver.bilevel.worst_case import (
    GaitAnalysis,
    analyse,
    analysis_sensitivity,
    best_treatment_start,
    gait_sweep,
    preop_gait,
    reach_nominal,
)
from solver.calibration.fit import calibrate
from solver.model.intervention import Intervention
from solver.model.parameters import to_units
from solver.ocp.gait_ocp import GaitOCP
from solver.ocp.solution import GaitSolution

from .cancel_watch import POLL_S, CancelWatch
from .context import EnqueuePart, JobCancelled, JobContext, OverTimeLimit, named_exception, ocp_for
from .fanout import start_parts
from .switched import run_switched

log = logging.getLogger("gaitplan.worker")


def run_job(job_id: str, settings: Settings | None = None, enqueue_part: EnqueuePart | None = None,
            hard_stop: Callable[[], None] | None = None) -> None:
    """Run the job under its lease (service/lifecycle.py); a sweep with ``options.parts`` > 1 or
    a multi-start analysis fans out through ``enqueue_part``. ``hard_stop``: how to end the process
    when a cancel is not obeyed within ``cancel_grace_s`` (worker/cancel_watch.py); None in-process."""
    settings = settings or get_settings()
    url, unit = settings.db_url(), Unit(job_id)
    got = lifecycle.start(url, unit, settings.lease_s, settings.max_job_s)
    if not isinstance(got, lifecycle.Started):
        return  # finished, cancelled, held by a live worker, or over its cap: nothing to do
    try:
        ctx = JobContext(settings, got.job, enqueue_part)
    except Exception as e:  # a row damaged outside the service: failed, never left running
        log.exception("job %s: its stored request cannot be read", job_id)
        lifecycle.finish(url, unit, JobState.failed, error=f"internal error: the job's stored request cannot be "
                         f"read ({named_exception(e)})")
        return

    def cancelled_now() -> None:
        # only where the job was still this process's to end: one that just finished keeps its process
        if lifecycle.finish(url, unit, JobState.cancelled, message={"message": "cancelled: its solve was stopped"}):
            assert hard_stop is not None
            hard_stop()

    watch = (CancelWatch(url, job_id, min(settings.lease_s / 4, POLL_S), settings.cancel_grace_s, cancelled_now)
             if hard_stop else contextlib.nullcontext())
    with Lease(url, unit, settings.lease_s) as ctx.lease, watch:
        try:
            result = _run(got.job, ctx)
        except lifecycle.LeaseLost:
            log.warning("job %s: its lease was taken over; this worker stops", job_id)
            return
        except JobCancelled:
            lifecycle.finish(url, unit, JobState.cancelled, message={"message": "cancelled"})
            return
        except ValueError as e:
            if _from_time_limit(e):
                lifecycle.finish(url, unit, JobState.failed, error=time_limit(settings))
                return
            lifecycle.finish(url, unit, JobState.failed, error=str(e), message={"message": f"failed: {e}"})
            return
        except (SoftTimeLimitExceeded, OverTimeLimit):
            lifecycle.finish(url, unit, JobState.failed, error=time_limit(settings))
            return
        except Exception as e:  # never a lost job: the reason goes into the row
            if ctx.over_time() or _from_time_limit(e):
                # The soft limit's exception, raised inside a C call (CasADi's DM → numpy), can
                # come out as another (SystemError: "returned a result with an exception set").
                lifecycle.finish(url, unit, JobState.failed, error=time_limit(settings))
                return
            log.exception("job %s crashed", job_id)
            lifecycle.finish(url, unit, JobState.failed, error=f"internal error: {named_exception(e)}")
            return
        if ctx.over_time():  # the soft limit was swallowed inside a solve: still over the limit
            lifecycle.finish(url, unit, JobState.failed, error=time_limit(settings))
            return
        if "fanned_out" in result:
            lifecycle.fan_out(url, job_id, f"split into {result['fanned_out']} parts over the workers")
            return
        result["attempts"] = got.attempts
        ok = result["status"] == "success"
        lifecycle.finish(url, unit, JobState.succeeded if ok else JobState.failed, result=result,
                         error=None if ok else (result["reason"] or "failed"),
                         message={"message": "done" if ok else f"failed: {result['reason']}",
                                  "elapsed_s": round(time.perf_counter() - ctx.t0, 2)})


Outcome = JobResult | Failed | FannedOut
"""What a runner returns: the job's result, an early failure, or the news that it runs in parts."""


def _from_time_limit(e: BaseException) -> bool:
    """Whether ``e`` was raised by, or while handling, the soft time limit."""
    seen: set[int] = set()
    cur: BaseException | None = e
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, (SoftTimeLimitExceeded, OverTimeLimit)):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def time_limit(settings: Settings) -> str:
    return f"time limit: the job ran longer than {settings.max_job_s} s (GAITPLAN_MAX_JOB_S)"


OptionsT = TypeVar("OptionsT", bound=Options)


@dataclass(frozen=True)
class Work:
    """What a gait job's runner is handed: the job's OCP, the pre-operative solution, the stored
    solutions, its options (its type's model) and intervention, and the context."""

    ocp: GaitOCP
    preop: GaitSolution
    stored: list[GaitSolution]
    options: Options
    ctx: JobContext
    hits: dict[str, int]

    @property
    def plan(self) -> Intervention:
        plan = self.ctx.request.plan()
        if plan is None:
            raise ValueError("intervention: this job type needs one")
        return plan

    @property
    def p_nom(self) -> tuple[float, ...]:
        return self.plan.nominal_internal()

    @property
    def box(self) -> Box:
        return self.plan.box_internal()

    @property
    def assessment(self) -> str:
        return self.plan.assessment

    def options_as(self, kind: type[OptionsT]) -> OptionsT:
        """The job's options as its type's model (``kind``)."""
        assert isinstance(self.options, kind), (type(self.options), kind)
        return self.options

    def fan_out(self) -> bool:
        return self.ctx.enqueue_part is not None


def _run(job: Job, ctx: JobContext) -> Outcome:
    req = ctx.request
    options = req.options_for(job.type)
    if job.type == JobType.switched_gait:
        assert isinstance(options, SwitchedOptions)
        return run_switched(options, ctx.progress)
    model = req.patient()
    ctx.progress({"stage": "build", "message": "loading the compiled gait OCP"})
    ocp = ocp_for(model, ctx.settings.solver_threads)
    stored = ctx.stored_gaits(ocp, model)
    others: list[GaitSolution] = []
    if not stored:  # a patient nobody has solved: start from the most similar patient of this clinic
        with session_scope(ctx.url) as s:
            others = other_patients_solutions(s, ctx.tenant, ocp.topology_family, ocp.solution_family,
                                              list(ocp.model.theta()))
    hits = {"n": 0}
    ocp.on_solution = ctx.keep
    t0 = time.perf_counter()
    try:
        preop = preop_gait(ocp, None, stored, ctx.progress, others)
        was_stored = any(preop is g for g in stored)
        hits["n"] += was_stored
        start = "stored solution" if was_stored else preop.start
        ctx.keep(preop, "preop")
        out = RUNNERS[JobType(job.type)](Work(ocp, preop, stored, options, ctx, hits))
    finally:
        ocp.on_solution = None
    if "fanned_out" in out:
        return out
    out["preop_start"] = start
    out["cache_hits"] = out.get("cache_hits", 0) + hits["n"]
    out["cached_solutions_available"] = len(stored)
    out["solve_wall_s"] = time.perf_counter() - t0
    return out


def run_preop(w: Work) -> PreopResult:
    return PreopResult(**w.preop.summary())


def run_predict(w: Work) -> PredictResult:
    pred = reach_nominal(w.ocp, w.p_nom, w.preop, w.stored, w.ctx.progress)
    if pred.homotopy is None:
        w.hits["n"] += 1
    w.ctx.keep(pred.nominal, "nominal")
    return PredictResult(**pred.summary())


def _start(w: Work, kind: JobType) -> tuple[float, ...]:
    """Where the upper level starts: the plan (a best treatment's, unless the plan lies outside its box)."""
    return best_treatment_start(w.box, w.p_nom) if kind == JobType.best_treatment else tuple(w.p_nom)


def _bilevel(w: Work, kind: JobType, starts: Starts, method: Method = Method.auto) -> GaitAnalysis:
    res = analyse(w.ocp, w.box, "best_treatment" if kind == JobType.best_treatment else "worst_case",
                  _start(w, kind), w.assessment, starts,
                  preop=w.preop, progress=w.ctx.progress, cancelled=w.ctx.is_cancelled, known=w.stored,
                  method=method)
    if res.search and res.search.starts and res.search.starts[-1]["reason"] == "cancelled":
        raise JobCancelled
    for role, sol in (("nominal", res.nominal), ("best" if kind == JobType.best_treatment else "worst", res.result)):
        if sol is not None:
            w.ctx.keep(sol, role)
    return res


def _analysis(kind: JobType) -> Runner:
    def run(w: Work) -> AnalysisResult | Failed | FannedOut:
        """One upper-level start per part when there are several (worker/fanout.py), else here."""
        opts = w.options_as(AnalysisOptions)
        if w.fan_out() and opts.parallel:
            box = w.box
            start = _start(w, kind)
            pts = start_points(box, start, opts.starts)
            if len(pts) > 1:
                pred = reach_nominal(w.ocp, start, w.preop, w.stored, w.ctx.progress)
                if pred.status != "success":
                    return {"status": "failed", "reason": f"homotopy to the start failed: {pred.reason}"}
                w.ctx.keep(pred.nominal, "nominal")
                assert w.ctx.enqueue_part is not None
                return start_parts(w.ctx.job_id, len(pts), w.ctx.url, w.ctx.enqueue_part,
                                   [PartInput(start=list(p)) for p in pts])
        res = _bilevel(w, kind, opts.starts, opts.method)
        out = AnalysisResult(**res.summary())
        out["cache_hits"] = sum(1 for e in out["evaluations"] if e["route"] == "memory")
        w.ctx.progress({"stage": "sensitivity", "message": "sensitivities at the plan and at the answer"})
        out.update(analysis_sensitivity(w.ocp, res))
        return out

    return run


def run_classical(w: Work) -> ClassicalResult:
    opts = w.options_as(ClassicalOptions)
    res = _bilevel(w, JobType.worst_case, opts.starts, opts.method)
    return ClassicalResult(**classical(w.ocp, w.box, w.p_nom, opts.samples, preop=w.preop, training=res,
                                       progress=w.ctx.progress))


def run_sweep(w: Work) -> SweepJobResult | Failed | FannedOut:
    """In ``options.parts`` parts that share the grid (worker/fanout.py), or here in one."""
    opts = w.options_as(SweepOptions)
    if opts.parts > 1 and w.fan_out():
        pred = reach_nominal(w.ocp, w.p_nom, w.preop, w.stored, w.ctx.progress)
        if pred.status != "success":
            return {"status": "failed", "reason": f"homotopy to p_nom failed: {pred.reason}"}
        w.ctx.keep(pred.nominal, "nominal")
        assert w.ctx.enqueue_part is not None
        grid = opts.points_per_axis ** len(w.plan.parameters)
        return start_parts(w.ctx.job_id, opts.parts, w.ctx.url, w.ctx.enqueue_part, grid_points=grid)
    sw = gait_sweep(w.ocp, w.box, opts.points_per_axis, w.p_nom, w.assessment, preop=w.preop,
                    progress=w.ctx.progress, cancelled=w.ctx.is_cancelled, known=w.stored)
    if sw.status == "cancelled":
        raise JobCancelled
    for sol in sw.solutions:  # cache hits too: the job lists every grid point's solution
        w.ctx.keep(sol, "solve")
    out = SweepJobResult(**sw.summary(lambda p: to_units(w.ocp.model.parameters, p)))
    out["cache_hits"] = sum(1 for q in sw.points if q["route"] == "memory")
    return out


def run_calibrate(w: Work) -> CalibrateResult:
    """The fit of ``options.fit`` (the OCP's p) to the job's measured gait, from the patient's values."""
    req, opts = w.ctx.request, w.options_as(CalibrateOptions)
    measured = req.measured()
    if measured is None:
        raise ValueError("gait: a calibration needs a measured gait")
    res = calibrate(w.ocp, measured,
                    patient=w.ocp.model.with_parameters(req.patient_parameters or w.ocp.model.parameters),
                    preop=w.preop, known=w.stored, max_evals=opts.max_evaluations, progress=w.ctx.progress,
                    cancelled=w.ctx.is_cancelled)
    if res.reason == "cancelled":
        raise JobCancelled
    if res.solution is not None:
        w.ctx.keep(res.solution, "calibrated")
    out = CalibrateResult(**res.summary())
    out["evaluations"] = list(res.evaluations)
    out["cache_hits"] = sum(1 for e in res.evaluations if e["route"] == "memory")
    return out


Runner = Callable[[Work], Outcome]
RUNNERS: dict[JobType, Runner] = {
    JobType.preop: run_preop,
    JobType.predict: run_predict,
    JobType.worst_case: _analysis(JobType.worst_case),
    JobType.best_treatment: _analysis(JobType.best_treatment),
    JobType.classical: run_classical,
    JobType.sweep: run_sweep,
    JobType.calibrate: run_calibrate,
}
"""The gait job types' runners; switched_gait runs the walker instead (worker/switched.py)."""
_missing = set(JOB_TYPES) - set(RUNNERS) - {JobType.switched_gait}
assert not _missing, f"job types without a runner: {_missing}"
