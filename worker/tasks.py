"""The one task: run a job by id (worker/runner.py does the work)."""

from __future__ import annotations

import os

from celery import shared_task

from service.settings import get_settings

from .fanout import run_part
from .runner import run_job

MAX_JOB_S = get_settings().max_job_s


@shared_task(name="gaitplan.run_job", acks_late=True, reject_on_worker_lost=True,
             soft_time_limit=MAX_JOB_S, time_limit=MAX_JOB_S + 60)
def run_job_task(job_id: str) -> None:
    """Soft limit: the job fails with the reason; the broker's visibility timeout is longer."""
    run_job(job_id, enqueue_part=lambda jid, k: run_part_task.delay(jid, k), hard_stop=_exit_child)


def _exit_child() -> None:
    """End this prefork child at once (the pool starts another; the message is delivered again)."""
    os._exit(1)


@shared_task(name="gaitplan.run_part", acks_late=True, reject_on_worker_lost=True,
             soft_time_limit=MAX_JOB_S, time_limit=MAX_JOB_S + 60)
def run_part_task(job_id: str, part: int) -> None:
    """One part of a fanned-out sweep (worker/fanout.py)."""
    run_part(job_id, part)
