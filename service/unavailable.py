"""What an answer says of a dependency that is down: that it is, not why (the why goes to the log)."""

from __future__ import annotations

import logging

log = logging.getLogger("gaitplan.api")


def logged_reason(what: str, exc: BaseException) -> str:
    """'database unavailable (…)' for an answer; the reason, which names hosts, ports, roles and
    databases, goes to the service's log only (an answer may go to anyone who reaches the port)."""
    reason = (str(getattr(exc, "orig", None) or exc).strip().splitlines() or [repr(exc)])[0][:300]
    log.warning("%s unavailable: %s", what, reason)
    return f"{what} unavailable (the service's log has the reason)"
