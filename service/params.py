"""Path and query parameters with their bounds, so that what no row can match is a 422 naming it."""

from __future__ import annotations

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
