"""The one task: run a job by id (worker/runner.py does the work)."""

from __future__ import annotations

from celery import shared_task

from .runner import run_job


@shared_task(name="gaitplan.run_job", acks_late=True, reject_on_worker_lost=True)
def run_job_task(job_id: str) -> None:
    run_job(job_id)
