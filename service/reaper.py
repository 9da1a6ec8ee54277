"""The reaper: jobs and parts whose lease went stale are queued again (service/lifecycle.py).

A worker killed as a whole (not only its solving child, whose message Celery redelivers at once)
leaves its message unacknowledged until the broker's visibility timeout, longer than the longest
job; a Redis restarted without persistence has forgotten the queued messages. Neither is asked
about: the API process looks at the leases every ``reaper_interval_s``. A running job or part
whose heartbeat is older than ``lease_s`` is queued again, a queued one waiting longer than
``queued_resend_s`` has its message sent again, and a fanned-out job whose parts have all
finished (its last part died before the join) is joined. The worker that picks a unit up
resumes from the stored solutions; a finished one is never run again.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from . import lifecycle
from .lifecycle import Unit

log = logging.getLogger("gaitplan.reaper")


class Reaper:
    def __init__(self, url: str, send: Callable[[Unit], None], join: Callable[[str], None],
                 lease_s: float, queued_resend_s: float) -> None:
        self.url, self.send, self.join = url, send, join
        self.lease_s, self.queued_resend_s = lease_s, queued_resend_s

    def sweep(self) -> lifecycle.Due:
        """One look: what was queued again, sent again, and joined."""
        due = lifecycle.due(self.url, self.lease_s, self.queued_resend_s)
        for unit in due.requeued:
            log.warning("%s: its lease went stale (worker lost); queued again", unit)
            self.send(unit)
        for unit in due.resent:
            log.warning("%s: queued for over %.0f s; its message is sent again", unit, self.queued_resend_s)
            self.send(unit)
        for job_id in due.to_join:
            log.warning("job %s: every part has finished; joined by the reaper", job_id)
            self.join(job_id)
        return due

    def run_every(self, interval_s: float, stop: threading.Event) -> None:
        while not stop.wait(interval_s):
            try:
                self.sweep()
            except Exception:  # the database is down: look again next time
                log.exception("reaper sweep failed")
