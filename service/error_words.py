"""What an answer or a job's row says of an error: its first line, and of a dependency that is
down only that it is (the why, which names hosts, ports and roles, goes to the log)."""

from __future__ import annotations

import logging

log = logging.getLogger("gaitplan.api")


def first_line(e: BaseException, limit: int = 200) -> str:
    """The first line of an exception's message (pydantic's next lines quote the values given)."""
    return (str(getattr(e, "orig", None) or e).strip().splitlines() or [repr(e)])[0][:limit]


def logged_reason(what: str, exc: BaseException) -> str:
    """'database unavailable (…)' for an answer; the reason goes to the service's log only (an
    answer may go to anyone who reaches the port)."""
    log.warning("%s unavailable: %s", what, first_line(exc, 300))
    return f"{what} unavailable (the service's log has the reason)"
