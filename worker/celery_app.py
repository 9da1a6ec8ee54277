"""The Celery app. The message carries only the job id; the job row is the source of truth.

acks_late + reject_on_worker_lost: a worker killed mid-job leaves the message unacknowledged,
so the broker redelivers it (after the visibility timeout, set above the longest allowed job).
One solve per process: prefork pool, one task at a time per child (CasADi/MUMPS are not
thread-safe).
"""

from __future__ import annotations

from celery import Celery

from service.settings import Settings, get_settings


def broker_url(settings: Settings) -> str:
    if settings.redis_url:
        return settings.redis_url
    raise RuntimeError("REDIS_URL is not set (gaitplan serve sets it to its embedded Redis)")


def make_celery(settings: Settings | None = None) -> Celery:
    settings = settings or get_settings()
    app = Celery("gaitplan", broker=broker_url(settings), include=["worker.tasks"])
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        task_ignore_result=True,
        worker_prefetch_multiplier=1,
        worker_pool="prefork",
        broker_transport_options={"visibility_timeout": settings.max_job_s + 600},
        broker_connection_retry_on_startup=True,
        task_default_queue="gaitplan",
        worker_hijack_root_logger=False,
    )
    return app


app = make_celery() if get_settings().redis_url else None
"""``celery -A worker.celery_app worker`` needs a module-level app; it exists when REDIS_URL is set."""
