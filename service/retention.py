"""Retention: rows about people that no erasure reaches are deleted once they are old enough.

``auth_failures`` holds client addresses and paths of refused requests, one row per guess, so it
grows with every attack: rows older than ``auth_failure_retention_days`` go. The audit log is
kept as long as the hospital's rules say (``audit_retention_days``; unset: for ever). Each API
process prunes on start and every ``RETENTION_INTERVAL_S``.
"""

from __future__ import annotations

import datetime as dt
import logging
import threading

from sqlalchemy import delete

from .models import AuditEvent, AuthFailure, now
from .storage import engine_for, rowcount

log = logging.getLogger("gaitplan.retention")
RETENTION_INTERVAL_S = 3600.0


def prune(url: str, auth_failure_days: float, audit_days: float | None) -> dict[str, int]:
    """Delete what is older than its retention; the number of rows deleted per table."""
    out = {}
    with engine_for(url).begin() as c:
        cut = now() - dt.timedelta(days=auth_failure_days)
        out["auth_failures"] = rowcount(c.execute(delete(AuthFailure).where(AuthFailure.at < cut)))
        if audit_days is not None:
            cut = now() - dt.timedelta(days=audit_days)
            out["audit_events"] = rowcount(c.execute(delete(AuditEvent).where(AuditEvent.at < cut)))
    return out


def run_every(url: str, auth_failure_days: float, audit_days: float | None, stop: threading.Event) -> None:
    while True:
        try:
            gone = prune(url, auth_failure_days, audit_days)
            if any(gone.values()):
                log.info("retention: deleted %s", gone)
        except Exception:  # the database is down: try again next time
            log.exception("retention prune failed")
        if stop.wait(RETENTION_INTERVAL_S):
            return
