"""The reaper: a job left ``running`` by a worker that died is queued again.

A worker killed as a whole (not only its solving child, which Celery redelivers at once) leaves
its message unacknowledged until the broker's visibility timeout, longer than the longest job.
So the API process looks: a job the database calls running that no live worker reports active
(``celery inspect active``), twice in a row, is set back to queued and enqueued — a conditional
UPDATE, so that of several API processes one re-queues it. The worker that picks it up resumes
from the stored solutions (the cache); a finished job is never run again, so the late original
message is a no-op. Fanned-out jobs (their parts are their own tasks) are left to the parts.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from sqlalchemy import exists, select, update

from .models import Job, JobPart
from .storage import session_scope

log = logging.getLogger("gaitplan.reaper")
ActiveJobs = Callable[[], set[str] | None]
"""The job ids live workers are running now; None when the broker cannot be asked."""


class Reaper:
    def __init__(self, url: str, active: ActiveJobs, enqueue: Callable[[str], None]) -> None:
        self.url, self.active, self.enqueue = url, active, enqueue
        self.suspects: set[str] = set()

    def running(self) -> set[str]:
        with session_scope(self.url) as s:
            return set(s.scalars(select(Job.id).where(
                Job.state == "running", ~exists().where(JobPart.job_id == Job.id))))

    def sweep(self) -> list[str]:
        """One look; returns the jobs queued again. The database is read before the workers are
        asked, so a job that starts in between is active by the time they answer."""
        running = self.running()
        active = self.active()
        if active is None:
            return []
        orphans = running - active
        again = orphans & self.suspects
        self.suspects = orphans - again
        requeued = []
        for job_id in sorted(again):
            with session_scope(self.url) as s:
                hit = s.execute(update(Job).where(Job.id == job_id, Job.state == "running").values(
                    state="queued", progress={"message": "queued again: its worker was lost"})).rowcount
            if hit == 1:
                log.warning("job %s was running on a lost worker; queued again", job_id)
                self.enqueue(job_id)
                requeued.append(job_id)
        return requeued

    def run_every(self, interval_s: float, stop: threading.Event) -> None:
        while not stop.wait(interval_s):
            try:
                self.sweep()
            except Exception:  # the database or the broker is down: look again next time
                log.exception("reaper sweep failed")


def celery_active(celery_app: object, timeout_s: float = 2.0) -> ActiveJobs:
    """Ask the workers (through the broker) which gaitplan jobs they are running."""

    def active() -> set[str] | None:
        try:
            replies = celery_app.control.inspect(timeout=timeout_s).active()  # type: ignore[attr-defined]
        except Exception:
            return None
        ids: set[str] = set()
        for tasks in (replies or {}).values():
            for t in tasks:
                if t.get("name") in ("gaitplan.run_job", "gaitplan.run_part") and t.get("args"):
                    ids.add(str(t["args"][0]))
        return ids

    return active
