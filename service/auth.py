"""API keys → tenant. ``Authorization: Bearer KEY``; keys are stored as SHA-256 hashes."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from .storage import hash_key, sessions, tenant_for_key

KEY_CACHE_S = 30.0
"""A verified key is trusted this long without a database read (a revocation takes this long)."""
_verified: dict[str, tuple[str, float]] = {}

bearer = HTTPBearer(auto_error=False, description="an API key from `gaitplan create-key TENANT`")


def db(request: Request) -> Iterator[Session]:
    s = sessions(request.app.state.settings.db_url())()
    try:
        yield s
    finally:
        s.close()


def tenant(
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
    s: Annotated[Session, Depends(db)],
) -> str:
    if creds is None or creds.scheme.lower() != "bearer":
        raise HTTPException(401, "missing API key (Authorization: Bearer KEY)", {"WWW-Authenticate": "Bearer"})
    digest = hash_key(creds.credentials)
    hit = _verified.get(digest)
    if hit is not None and time.monotonic() - hit[1] < KEY_CACHE_S:
        return hit[0]
    t = tenant_for_key(s, creds.credentials)
    if t is None:
        raise HTTPException(401, "invalid API key", {"WWW-Authenticate": "Bearer"})
    if len(_verified) > 10_000:
        _verified.clear()
    _verified[digest] = (t, time.monotonic())
    return t


Tenant = Annotated[str, Depends(tenant)]
DB = Annotated[Session, Depends(db)]
