"""What ``/health`` checks beyond a database and a queue that answer: a SQLite file's disk with room
left (a full disk answers ``SELECT 1`` while every write fails), and queued jobs that no worker takes."""

from __future__ import annotations

import datetime as dt
import shutil
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.engine import make_url

from .lifecycle import JobState
from .models import Job
from .settings import Settings
from .storage import session_scope

MIN_FREE_BYTES = 100 * 1024 * 1024
"""Below this free space on a SQLite database's disk ``/health`` is 503 (a stored solution is ~50 kB,
a measured gait up to a few MB)."""


def unattended(settings: Settings) -> dict[str, str]:
    """'disk' and 'workers' → what is wrong, for those that are."""
    out: dict[str, str] = {}
    url = make_url(settings.db_url())
    if url.get_backend_name() == "sqlite" and url.database and url.database != ":memory:":
        free = shutil.disk_usage(Path(url.database).resolve().parent).free
        if free < MIN_FREE_BYTES:
            out["disk"] = f"{free / 2**20:.0f} MB free beside the database (below {MIN_FREE_BYTES / 2**20:.0f} MB)"
    since = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=settings.queued_resend_s)
    with session_scope(settings.db_url()) as s:
        running = s.scalar(select(func.count()).select_from(Job).where(Job.state == JobState.running))
        waiting = s.scalar(select(func.count()).select_from(Job).where(Job.state == JobState.queued,
                                                                        Job.created_at < since))
    if waiting and not running:
        out["workers"] = (f"{waiting} job(s) queued for over {settings.queued_resend_s:.0f} s and none running: "
                          "is a worker up?")
    return out
