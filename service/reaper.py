"""The reaper: jobs that a lost worker or a lost broker would leave hanging are queued again.

*Running, but no live worker runs it.* A worker killed as a whole (not only its solving child,
which Celery redelivers at once) leaves its message unacknowledged until the broker's visibility
timeout, longer than the longest job. *Queued, but no message for it anywhere.* A Redis that was
restarted without persistence has lost the queued messages. So the API process looks every
``reaper_interval_s``: a job the database calls running that no live worker reports active, or
queued for longer than ``QUEUED_GRACE_S`` with its message neither in the broker's queue nor
reserved or active on a worker, twice in a row, is enqueued again — after a conditional UPDATE,
so that of several API processes one does it. The worker that picks it up resumes from the stored
solutions (the cache); a finished job is never run again, so a late original message is a no-op.
Fanned-out jobs (their parts are their own tasks) are left to the parts.
"""

from __future__ import annotations

import base64
import datetime as dt
import json
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

from sqlalchemy import exists, select, update

from .models import Job, JobPart, now
from .storage import session_scope

log = logging.getLogger("gaitplan.reaper")
QUEUED_GRACE_S = 30.0
"""A queued job younger than this may still be on its way to the broker."""
TASKS = ("gaitplan.run_job", "gaitplan.run_part")


@dataclass(frozen=True)
class View:
    """What the workers and the broker hold: job ids running on a live worker, and every job id
    with a message somewhere (the queue, a worker's reserved or active tasks)."""

    active: set[str]
    present: set[str]


Look = Callable[[], View | None]
"""None when the broker cannot be asked (nothing is reaped then)."""


class Reaper:
    def __init__(self, url: str, look: Look, enqueue: Callable[[str], None],
                 queued_grace_s: float = QUEUED_GRACE_S) -> None:
        self.url, self.look, self.enqueue, self.grace = url, look, enqueue, queued_grace_s
        self.suspects: set[str] = set()

    def unfinished(self) -> tuple[set[str], set[str]]:
        """(running, queued longer than the grace), without fanned-out jobs."""
        old = now() - dt.timedelta(seconds=self.grace)
        with session_scope(self.url) as s:
            rows = s.execute(select(Job.id, Job.state, Job.created_at).where(
                Job.state.in_(("running", "queued")), ~exists().where(JobPart.job_id == Job.id))).all()
        aware = [(r.id, r.state, r.created_at.replace(tzinfo=dt.UTC) if r.created_at.tzinfo is None
                  else r.created_at) for r in rows]
        return ({i for i, st, _ in aware if st == "running"},
                {i for i, st, c in aware if st == "queued" and c < old})

    def sweep(self) -> list[str]:
        """One look; returns the jobs enqueued again. The database is read before the broker is
        asked, so a job that starts or is sent in between is seen by the time it answers."""
        running, queued = self.unfinished()
        view = self.look()
        if view is None:
            return []
        orphans = {(j, "running") for j in running - view.active} | {(j, "queued") for j in queued - view.present}
        again = orphans & self.suspects
        self.suspects = orphans - again
        requeued = []
        for job_id, state in sorted(again):
            why = "its worker was lost" if state == "running" else "its message was lost (the broker restarted?)"
            with session_scope(self.url) as s:
                hit = s.execute(update(Job).where(Job.id == job_id, Job.state == state).values(
                    state="queued", progress={"message": f"queued again: {why}"})).rowcount
            if hit == 1:
                log.warning("job %s: %s; queued again", job_id, why)
                self.enqueue(job_id)
                requeued.append(job_id)
        return requeued

    def run_every(self, interval_s: float, stop: threading.Event) -> None:
        while not stop.wait(interval_s):
            try:
                self.sweep()
            except Exception:  # the database or the broker is down: look again next time
                log.exception("reaper sweep failed")


def _job_ids(tasks: list[dict]) -> set[str]:
    return {str(t["args"][0]) for t in tasks if t.get("name") in TASKS and t.get("args")}


def celery_look(celery_app: object, queue: str = "gaitplan", timeout_s: float = 2.0) -> Look:
    """Ask the workers (active, reserved) and read the broker's queue (Redis: a list of messages
    whose base64 body is [args, kwargs, embed])."""

    def look() -> View | None:
        try:
            insp = celery_app.control.inspect(timeout=timeout_s)  # type: ignore[attr-defined]
            active_r, reserved_r = insp.active() or {}, insp.reserved() or {}
            with celery_app.connection_for_read() as conn:  # type: ignore[attr-defined]
                raw = conn.default_channel.client.lrange(queue, 0, -1)
        except Exception:
            return None
        active = set().union(*(_job_ids(t) for t in active_r.values())) if active_r else set()
        present = set(active)
        for t in reserved_r.values():
            present |= _job_ids(t)
        for m in raw:
            try:
                msg = json.loads(m)
                if msg.get("headers", {}).get("task") in TASKS:
                    present.add(str(json.loads(base64.b64decode(msg["body"]))[0][0]))
            except (ValueError, KeyError, IndexError, TypeError):
                continue
        return View(active, present)

    return look
