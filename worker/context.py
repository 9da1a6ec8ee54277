"""What a running job or part carries: its progress writes (throttled), cancellation checks and
the solution cache; and the OCP of a patient model, built once per process."""

from __future__ import annotations

import json
import time
from collections.abc import Callable

from service import lifecycle
from service.error_words import first_line
from service.job_request import FrozenRequest
from service.models import Job
from service.settings import Settings
from service.storage import cached_solutions, link, session_scope, solution_at, store_solution
from solver.bilevel.worst_case import usable
from solver.model.patient import PatientModel
from solver.ocp.gait_ocp import GaitOCP
from solver.ocp.options import OCPOptions
from solver.ocp.solution import GaitSolution
from solver.summaries import ProgressEvent

ANSWER_ROLES = ("worst", "best", "calibrated")
"""Roles of a search's answer: its gait replaces another stored at its p (a path to p that found
another local gait), so that the job's answer row holds the gait its φ is of."""

EnqueuePart = Callable[[str, int], None]
"""(job id, part) → the part's task is on the queue."""
_OCPS: dict[str, GaitOCP] = {}
"""One OCP per patient model in this process (built from the compiled cache on disk)."""


class JobCancelled(Exception):
    pass


class OverTimeLimit(Exception):
    """The job ran past ``max_job_s``. Celery's soft limit raises in the solving thread; one that
    lands inside IPOPT is swallowed there (CasADi reports a KeyboardInterrupt and goes on), so
    the job's own clock is checked too."""


def ocp_for(model: PatientModel, threads: int = 2) -> GaitOCP:
    key = json.dumps([model.to_dict(), threads], sort_keys=True)
    if key not in _OCPS:
        if len(_OCPS) >= 8:
            _OCPS.pop(next(iter(_OCPS)))
        _OCPS[key] = GaitOCP(model, OCPOptions(threads=threads))
    return _OCPS[key]


class JobContext:
    """Progress writes (throttled), cancellation checks and the solution cache of one job."""

    def __init__(self, settings: Settings, job: Job, enqueue_part: EnqueuePart | None = None) -> None:
        self.settings, self.url = settings, settings.db_url()
        self.job_id, self.tenant, self.patient_id = job.id, job.tenant_id, job.patient_id
        self.request = FrozenRequest.of(job)
        self.last_write = 0.0
        self.t0 = time.perf_counter()
        self.enqueue_part = enqueue_part
        self.lease: lifecycle.Lease | None = None

    def lease_lost(self) -> bool:
        return self.lease is not None and self.lease.lost.is_set()

    def is_cancelled(self) -> bool:
        return self.lease_lost() or lifecycle.cancel_requested(self.url, self.job_id)

    def over_time(self) -> bool:
        return time.perf_counter() - self.t0 > self.settings.max_job_s

    def progress(self, event: ProgressEvent) -> None:
        t = time.perf_counter()
        if self.lease_lost():
            raise lifecycle.LeaseLost
        if self.over_time():
            raise OverTimeLimit
        if t - self.last_write >= self.settings.progress_interval_s or event.get("stage") in ("preop", "classical"):
            self.last_write = t
            lifecycle.progress(self.url, self.job_id, {**event, "elapsed_s": round(t - self.t0, 2)})
        if event.get("stage") != "bobyqa" and self.is_cancelled():
            raise JobCancelled

    def stored_gaits(self, ocp: GaitOCP, model: PatientModel) -> list[GaitSolution]:
        """This clinic's converged solutions of ``ocp``, nearest to where the job works first, and
        g(p_pre) among them if it is stored."""
        with session_scope(self.url) as s:
            known = cached_solutions(s, self.tenant, ocp.solution_family, near=focus(self.request, model))
            pre = solution_at(s, self.tenant, ocp.solution_family, list(model.p()))
        return usable(ocp, known + ([pre] if pre is not None else []))

    def keep(self, sol: GaitSolution, role: str = "solve") -> None:
        """Store ``sol`` and link it to the job in ``role``; an answer (``ANSWER_ROLES``) replaces
        another gait stored at its p (``store_solution``)."""
        if not sol.success:
            return
        with session_scope(self.url) as s:
            sid = store_solution(s, self.tenant, self.patient_id, sol, replace=role in ANSWER_ROLES)
            link(s, self.job_id, sid, role)


def focus(req: FrozenRequest, model: PatientModel) -> list[float]:
    """Where a job works: p_nom if it has an intervention, else p_pre (the cache's nearest first)."""
    plan = req.plan()
    return list(plan.nominal_internal()) if plan is not None else list(model.p())


def named_exception(e: BaseException) -> str:
    """An unexpected exception for the job's row: its type and the start of its message; the
    traceback, with the code's paths, goes to the worker's log only."""
    return f"{type(e).__name__}: {first_line(e)}; the worker's log holds the traceback"
