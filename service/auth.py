"""API keys → tenant. ``Authorization: Bearer KEY``; keys are stored as SHA-256 hashes."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from .storage import sessions, tenant_for_key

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
    t = tenant_for_key(s, creds.credentials)
    if t is None:
        raise HTTPException(401, "invalid API key", {"WWW-Authenticate": "Bearer"})
    return t


Tenant = Annotated[str, Depends(tenant)]
DB = Annotated[Session, Depends(db)]
