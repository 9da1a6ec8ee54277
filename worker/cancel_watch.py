"""A cancelled job whose solver cannot stop: the worker process exits, as Celery's own
``revoke(terminate=True)`` would end it.

A job stops at its next step once its cancel is requested (``JobContext.progress``). One long
IPOPT solve has no step: the classical robust OCP (6.7) is one NLP of every scenario and can run
for many minutes, and an erasure waits for the job (409). Past ``grace_s`` after the request the
watch calls ``stop``: the runner marks the job cancelled (it holds the lease) and, only if that
write took (the job had not finished meanwhile), exits the Celery prefork child; the pool starts
another, and the message delivered again (``reject_on_worker_lost``) finds the job finished. Every
solution the job had converged to is already stored. The watch polls every ``POLL_S`` at most, so
the stop comes ``grace_s`` to ``grace_s + POLL_S`` after the request.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from service.lifecycle import cancel_requested

log = logging.getLogger("gaitplan.worker")
POLL_S = 5.0
"""The longest wait between two looks at the job's cancel (the lease's beat, if shorter)."""


class CancelWatch:
    """A daemon thread that polls the job's ``cancel_requested`` every ``every_s`` while the block runs."""

    def __init__(self, url: str, job_id: str, every_s: float, grace_s: float, stop: Callable[[], None]) -> None:
        self.url, self.job_id, self.every, self.grace, self._stop = url, job_id, every_s, grace_s, stop
        self.done = threading.Event()
        self._lock = threading.Lock()
        """Held while ``stop`` runs, and by ``__exit__`` to set ``done``: the block cannot end (and the
        process go on to its next task) while the watch is stopping it, nor be stopped after it ended."""
        self.thread = threading.Thread(target=self._run, daemon=True, name=f"gaitplan-cancel-{job_id}")

    def _run(self) -> None:
        seen: float | None = None
        while not self.done.wait(self.every):
            try:
                if seen is None and cancel_requested(self.url, self.job_id):
                    seen = time.monotonic()
            except Exception:  # the database is away for a moment: the next poll may reach it
                continue
            if seen is not None and time.monotonic() - seen >= self.grace:
                with self._lock:
                    if self.done.is_set():
                        return
                    log.warning("job %s: cancelled %.0f s ago and still solving; its worker process stops",
                                self.job_id, time.monotonic() - seen)
                    self._stop()
                return

    def __enter__(self) -> CancelWatch:
        self.thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        with self._lock:
            self.done.set()
        self.thread.join(5)
