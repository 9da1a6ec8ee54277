"""The job lifecycle, in one place: the states of jobs and of their parts, and every transition
(submit, start with the attempt cap, heartbeat, finish, cancel, fan out, requeue).

Liveness is a lease. A running job or part holds ``lease_owner`` (host:pid) and a
``heartbeat_at`` that its worker renews every ``lease_s / 4`` (a thread: CasADi releases the
GIL while it solves). The reaper (service/reaper.py) requeues a running job or part whose
heartbeat is older than ``lease_s`` and re-sends the message of one queued for longer than
``queued_resend_s`` (a broker restarted without persistence forgets its queue). Duplicate
messages are harmless: ``start`` is a conditional UPDATE, so a job runs on one worker at a time,
and a finished job is never started again. A message redelivered after its worker process died
on this host takes the lease over at once (the owner's pid is gone).

A fanned-out job's lease belongs to its parts (``lease_owner = PARTS``): it is alive while they
are, and the part that finishes last writes its result (worker/fanout.py ``join``).
"""

from __future__ import annotations

import datetime as dt
import os
import secrets
import socket
import threading
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, cast

from sqlalchemy import and_, exists, or_, select, update
from sqlalchemy.orm import Session

from solver.ocp.solution import json_safe
from solver.summaries import ProgressEvent, SweepSummary

from .job_results import Failed, JobMessage, JobResult, PartInput
from .models import Job, JobPart, now
from .storage import rowcount, session_scope


class JobState(StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


ACTIVE = (JobState.queued, JobState.running)
FINAL = (JobState.succeeded, JobState.failed, JobState.cancelled)
MAX_ATTEMPTS = 3
"""A job or part whose worker dies this often (killed for memory each time, say) fails with the
reason instead of being redelivered for ever."""
PARTS = "parts"
"""The lease owner of a job that has fanned out: its parts hold the leases."""


def _pid_namespace() -> str:
    try:
        return str(os.stat("/proc/self/ns/pid").st_ino)
    except OSError:
        return "-"


_NONCE = [secrets.token_hex(4)]
os.register_at_fork(after_in_child=lambda: _NONCE.__setitem__(0, secrets.token_hex(4)))


def me() -> str:
    """This process as a lease owner: host and PID namespace (containers may share a hostname),
    pid, and a nonce drawn at its start (a reused pid is another owner)."""
    return f"{socket.gethostname()}/{_pid_namespace()}:{os.getpid()}:{_NONCE[0]}"


def owner_pid(owner: str) -> int:
    return int(owner.split(":")[-2])


def owner_gone(owner: str | None) -> bool:
    """Is the lease's owner a process of this host and PID namespace that no longer runs, or this
    very process, which runs one unit at a time (Celery's prefork pool) and so holds no lease of a
    unit it is asked to start again? Anywhere else: not known, the lease must go stale."""
    if not owner or owner == PARTS or owner.count(":") != 2:
        return False
    where, pid, nonce = owner.split(":")
    mine = me().split(":")
    if where != mine[0] or not pid.isdecimal():
        return False
    if int(pid) == os.getpid():
        return True  # this process (same nonce), or an earlier one whose pid it reuses
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def _aware(t: dt.datetime | None) -> dt.datetime | None:
    return t.replace(tzinfo=dt.UTC) if t is not None and t.tzinfo is None else t


def fresh(heartbeat: dt.datetime | None, lease_s: float) -> bool:
    hb = _aware(heartbeat)
    return hb is not None and (now() - hb).total_seconds() < lease_s


@dataclass(frozen=True)
class Unit:
    """What a worker runs: a job, or part ``part`` of a fanned-out job."""

    job_id: str
    part: int | None = None

    def __str__(self) -> str:
        return self.job_id if self.part is None else f"{self.job_id} part {self.part + 1}"

    def where(self) -> Any:
        if self.part is None:
            return Job.id == self.job_id
        return and_(JobPart.job_id == self.job_id, JobPart.part == self.part)

    @property
    def table(self) -> type[Job] | type[JobPart]:
        return Job if self.part is None else JobPart


# -- the API's transitions --------------------------------------------------------------------


def submit(job: Job) -> Job:
    """A new job is queued; its lease starts with the message on its way to the broker."""
    job.state, job.heartbeat_at, job.lease_owner = JobState.queued, now(), None
    job.progress = {"message": "queued"}
    return job


def could_not_enqueue(s: Session, job: Job, reason: str) -> None:
    job.state, job.error, job.finished_at = JobState.failed, f"could not reach the job queue: {reason}", now()
    s.commit()


def cancel(s: Session, job: Job) -> Job:
    """Queued: cancelled at once. Running: asked to stop (at its next step). Finished: unchanged.
    Conditional UPDATEs, as ``start``'s: a worker that starts the job meanwhile keeps it running
    (and sees the request) instead of the row being overwritten as cancelled; one that finishes it
    meanwhile leaves it finished and never asked to stop (the caller sees the final state)."""
    if job.state not in FINAL:
        s.execute(update(Job).where(Job.id == job.id, Job.state.not_in(FINAL)).values(cancel_requested=True))
        if job.state == JobState.queued:
            s.execute(update(Job).where(Job.id == job.id, Job.state == JobState.queued).values(
                state=JobState.cancelled, finished_at=now(),
                progress={**(job.progress or {}), "message": "cancelled before it started"}))
        s.commit()
        s.refresh(job)
    return job


# -- the worker's transitions -----------------------------------------------------------------


@dataclass
class Started:
    """A unit this worker now holds the lease of: the job row (detached) and the part's fields."""

    job: Job
    attempts: int
    parts: int = 1
    given: PartInput | None = None


@dataclass(frozen=True)
class NotStarted:
    """Nothing to run; ``join``: a part was just ended (cancelled, or over its cap), so the
    caller joins the job (worker/fanout.py)."""

    join: bool = False


def start(url: str, unit: Unit, lease_s: float, max_job_s: float | None = None) -> Started | NotStarted:
    """Take the lease of ``unit`` if nobody live holds it: queued, or running with a stale lease
    or a dead owner. Not if it is finished, held by a live worker, a job whose parts hold its
    lease, cancelled, over the attempt cap or past ``max_job_s`` since it first started (both
    fail it with the reason)."""
    with session_scope(url) as s:
        job = s.get(Job, unit.job_id)
        part = s.get(JobPart, (unit.job_id, unit.part)) if unit.part is not None else None
        row: Job | JobPart | None = job if unit.part is None else part
        if job is None or row is None or row.state in FINAL or job.state in FINAL:
            return NotStarted()
        if part is None and job.lease_owner == PARTS:
            return NotStarted()  # its parts run it; a redelivered parent message must not start them again
        if row.state == JobState.running and fresh(row.heartbeat_at, lease_s) and not owner_gone(row.lease_owner):
            return NotStarted()
        # The row as read: a heartbeat or another start in between makes the UPDATE match nothing.
        guard = and_(unit.where(), unit.table.state == row.state, unit.table.attempts == row.attempts,
                     unit.table.heartbeat_at.is_(None) if row.heartbeat_at is None
                     else unit.table.heartbeat_at == row.heartbeat_at,
                     unit.table.lease_owner.is_(None) if row.lease_owner is None
                     else unit.table.lease_owner == row.lease_owner)
        ended: dict[str, Any] = {"finished_at": now(), "lease_owner": None}
        what = "job" if part is None else f"part {part.part + 1}/{part.parts}"
        error = None
        if row.attempts >= MAX_ATTEMPTS:
            error = f"the worker running this {what} was lost {row.attempts} times; not retried again"
        started = _aware(job.started_at)
        if part is None and max_job_s is not None and started is not None and \
                (now() - started).total_seconds() > max_job_s:
            error = f"time limit: the job ran longer than {max_job_s:.0f} s over its attempts (GAITPLAN_MAX_JOB_S)"
        if job.cancel_requested:
            got = rowcount(s.execute(update(unit.table).where(guard).values(state=JobState.cancelled, **ended)))
            return NotStarted(join=part is not None and got == 1)
        if error is not None:
            reason = {"error": error} if part is None else {"result": {"status": "failed", "reason": error}}
            got = rowcount(s.execute(update(unit.table).where(guard).values(state=JobState.failed, **ended, **reason)))
            return NotStarted(join=part is not None and got == 1)
        attempts = row.attempts + 1
        if rowcount(s.execute(update(unit.table).where(guard).values(
                state=JobState.running, attempts=attempts, lease_owner=me(), heartbeat_at=now()))) != 1:
            return NotStarted()
        if part is None:
            job.started_at = job.started_at or now()
            job.progress = {"message": "resumed after a worker was lost" if attempts > 1 else "starting"}
        s.flush()
        s.refresh(job)
        s.expunge(job)
        given = cast(PartInput | None, (part.result or {}).get("input")) if part else None
        return Started(job, attempts, part.parts if part else 1, given)


class LeaseLost(Exception):
    """The lease went stale and was taken over (or the unit was cancelled meanwhile): this
    worker stops, writing nothing more; the holder carries on from the stored solutions."""


def cancel_requested(url: str, job_id: str) -> bool:
    """Whether the job's cancel was asked for (or the job is gone: erased)."""
    with session_scope(url) as s:
        j = s.get(Job, job_id)
        return bool(j is None or j.cancel_requested)


def heartbeat(url: str, unit: Unit) -> bool:
    """Renew the lease; False if it is no longer ours (requeued after it went stale)."""
    with session_scope(url) as s:
        return rowcount(s.execute(update(unit.table).where(
            unit.where(), unit.table.state == JobState.running, unit.table.lease_owner == me()
        ).values(heartbeat_at=now()))) == 1


class Lease:
    """A thread that renews the lease of ``unit`` every ``lease_s / 4`` while the block runs."""

    def __init__(self, url: str, unit: Unit, lease_s: float) -> None:
        self.url, self.unit, self.every = url, unit, max(lease_s / 4, 0.05)
        self.stop = threading.Event()
        self.lost = threading.Event()
        """Set when a heartbeat finds the lease no longer this process's (JobContext checks it)."""
        self.thread = threading.Thread(target=self._run, daemon=True, name=f"gaitplan-lease-{unit}")

    def _run(self) -> None:
        while not self.stop.wait(self.every):
            try:
                if not heartbeat(self.url, self.unit):
                    self.lost.set()
                    return
            except Exception:  # the database is away for a moment: the next beat may reach it
                continue

    def __enter__(self) -> Lease:
        self.thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop.set()
        self.thread.join(5)


def progress(url: str, job_id: str, event: ProgressEvent) -> None:
    """The running job's progress (a finished job's last words stay)."""
    with session_scope(url) as s:
        s.execute(update(Job).where(Job.id == job_id, Job.state == JobState.running)
                  .values(progress=json_safe(event)))


def finish(url: str, unit: Unit, state: JobState, result: JobResult | SweepSummary | Failed | None = None,
           error: str | None = None, message: JobMessage | None = None) -> bool:
    """Running → ``state``, by the lease's holder only (a worker whose lease went stale and was
    taken over writes nothing). A part's result goes to its row; the caller joins the job."""
    values: dict[str, Any] = {"state": state, "finished_at": now(), "lease_owner": None}
    if result is not None:
        values["result"] = json_safe(result)
    if unit.part is None:
        values["error"] = error
        if message is not None:
            values["progress"] = json_safe(message)
    with session_scope(url) as s:
        return rowcount(s.execute(update(unit.table).where(
            unit.where(), unit.table.state == JobState.running, unit.table.lease_owner == me()
        ).values(**values))) == 1


def fan_out(url: str, job_id: str, message: str) -> None:
    """The job's lease passes to its parts (the parent task ends here)."""
    with session_scope(url) as s:
        s.execute(update(Job).where(Job.id == job_id, Job.state == JobState.running, Job.lease_owner == me())
                  .values(lease_owner=PARTS, progress={"message": message}))


def new_part(job_id: str, k: int, parts: int, given: PartInput | None) -> JobPart:
    return JobPart(job_id=job_id, part=k, parts=parts, state=JobState.queued, heartbeat_at=now(),
                   result={"input": given} if given else None)


def join_write(s: Session, job_id: str, state: JobState, values: dict[str, Any]) -> None:
    """The joined job's final state, written once (conditional on it still running)."""
    s.execute(update(Job).where(Job.id == job_id, Job.state == JobState.running).values(
        **values, state=state, finished_at=now(), lease_owner=None))


# -- the reaper's transitions -----------------------------------------------------------------


@dataclass(frozen=True)
class Due:
    """What a reaper look found: units to send again, and fanned-out jobs whose parts are done."""

    requeued: list[Unit]
    resent: list[Unit]
    to_join: list[str]


def _stale_before(lease_s: float) -> dt.datetime:
    return now() - dt.timedelta(seconds=lease_s)


def due(url: str, lease_s: float, queued_resend_s: float) -> Due:
    """Running units whose lease is stale are queued again (each by a conditional UPDATE, so
    that of several API processes one does it); queued ones waiting longer than
    ``queued_resend_s`` have their message sent again."""

    def overdue(table: type[Job] | type[JobPart]) -> Any:
        def older(t: dt.datetime) -> Any:
            return or_(table.heartbeat_at.is_(None), table.heartbeat_at < t)

        return or_(and_(table.state == JobState.running, older(_stale_before(lease_s))),
                   and_(table.state == JobState.queued, older(_stale_before(queued_resend_s))))

    with session_scope(url) as s:
        jobs = s.execute(select(Job.id, Job.state, Job.heartbeat_at).where(
            or_(Job.lease_owner.is_(None), Job.lease_owner != PARTS), overdue(Job))).all()
        parts = s.execute(select(JobPart.job_id, JobPart.part, JobPart.state, JobPart.heartbeat_at)
                          .join(Job, Job.id == JobPart.job_id).where(Job.state == JobState.running,
                                                                       overdue(JobPart))).all()
        to_join = list(s.scalars(select(Job.id).where(
            Job.state == JobState.running, Job.lease_owner == PARTS,
            ~exists().where(JobPart.job_id == Job.id, JobPart.state.in_(ACTIVE)))))
    rows = [(Unit(r.id), r.state, r.heartbeat_at) for r in jobs] + \
        [(Unit(r.job_id, r.part), r.state, r.heartbeat_at) for r in parts]
    requeued: list[Unit] = []
    resent: list[Unit] = []
    for unit, state, hb in rows:
        guard = and_(unit.where(), unit.table.state == state,
                     unit.table.heartbeat_at.is_(None) if hb is None else unit.table.heartbeat_at == hb)
        values: dict[str, Any] = {"heartbeat_at": now()}
        if state == JobState.running:
            values |= {"state": JobState.queued, "lease_owner": None}
        with session_scope(url) as s:
            if rowcount(s.execute(update(unit.table).where(guard).values(**values))) != 1:
                continue
            if state == JobState.running:
                why = "its worker was lost" if unit.part is None else f"the worker of part {unit.part + 1} was lost"
                s.execute(update(Job).where(Job.id == unit.job_id).values(
                    progress={"message": f"queued again: {why}"}))
        (requeued if state == JobState.running else resent).append(unit)
    return Due(requeued, resent, to_join)


def unfinished(url: str) -> list[Unit]:
    """Every queued or running job, and every queued or running part of a running job, oldest
    first (``gaitplan serve`` sends them again when it starts)."""
    with session_scope(url) as s:
        jobs = [Unit(i) for i in s.scalars(select(Job.id).where(
            Job.state.in_(ACTIVE), or_(Job.lease_owner.is_(None), Job.lease_owner != PARTS))
            .order_by(Job.created_at))]
        parts = [Unit(r.job_id, r.part) for r in s.execute(
            select(JobPart.job_id, JobPart.part).join(Job, Job.id == JobPart.job_id).where(
                Job.state == JobState.running, JobPart.state.in_(ACTIVE)).order_by(Job.created_at, JobPart.part))]
    return jobs + parts
