"""Path and query parameters with their bounds, so that what no row can match is a 422 naming it."""

from __future__ import annotations

import re
from typing import Annotated

from fastapi import Path, Query

from .lifecycle import JobState

PSEUDONYM = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
PatientId = Annotated[str, Path(pattern=PSEUDONYM, description="the clinic's pseudonym of the patient")]
UUID = r"^[0-9a-fA-F-]{1,36}$"
Uuid = Annotated[str, Path(pattern=UUID, description="an id the service assigned")]
SolutionId = Annotated[int, Path(ge=1, le=2**31 - 1, description="a stored solution's id")]
Limit = Annotated[int, Query(ge=1, le=1000, description="at most this many rows")]
Phase = Annotated[int, Query(ge=1, le=2, description="1: right foot on the ground, 2: left foot")]
StateFilter = Annotated[JobState | None, Query(description="only jobs in this state")]
Token = Annotated[str | None, Query(max_length=200, description="a signed link's token")]

NO_ROUTE = "(no such route)"
"""The audit's route of a path no route matched: the path itself may hold anything a client typed."""
_ID = re.compile(PSEUDONYM)


def kept_id(v: object) -> str:
    """A path id as the audit keeps it: one that could be an id, else not its text (a client may
    type a child's name where a pseudonym belongs; the 422 refuses it, the audit must not keep it)."""
    return str(v)[:64] if _ID.match(str(v)) else "(not an id; not kept)"


def kept_path(path: str) -> str:
    """A path as ``auth_failures`` keeps it (no route is matched yet): each segment that could be
    an id or a route's word, the others replaced."""
    return "/".join(seg if not seg or _ID.match(seg) else "(not kept)" for seg in path.split("/"))[:200]
