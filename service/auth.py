"""API keys → tenant. ``Authorization: Bearer KEY``; keys are stored as SHA-256 hashes and checked on
every request (no cache: a revoked key is refused at once).

A request makes as few trips between the event loop and the thread pool as it can (each is two
thread switches and a GIL hand-over, which under load is most of a short request's latency): the
key lookup is one, the route one (FastAPI validates a route's response model in the pool too);
the session is opened in the loop (no I/O) and, on SQLite, closed there too (a local call of
microseconds; over a network it is closed in the pool)."""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from .models import ApiKey
from .storage import key_row, sessions

bearer = HTTPBearer(auto_error=False, description="an API key from `gaitplan create-key TENANT`")


async def db(request: Request) -> AsyncIterator[Session]:
    url = request.app.state.settings.db_url()
    s = sessions(url)()
    try:
        yield s
    finally:
        if url.startswith("sqlite"):
            s.close()
        else:
            await run_in_threadpool(s.close)


def principal(
    request: Request,
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
    s: Annotated[Session, Depends(db)],
) -> ApiKey:
    """The key's row, looked up on every request (a revoked key stops working at once); the key
    id is left on the request for the audit log."""
    if creds is None or creds.scheme.lower() != "bearer":
        raise HTTPException(401, "missing API key (Authorization: Bearer KEY)", {"WWW-Authenticate": "Bearer"})
    key = key_row(s, creds.credentials)
    if key is None:
        raise HTTPException(401, "invalid or revoked API key", {"WWW-Authenticate": "Bearer"})
    request.state.audit = (key.tenant_id, key.id)
    return key


async def tenant(key: Annotated[ApiKey, Depends(principal)]) -> str:
    return key.tenant_id


async def admin(key: Annotated[ApiKey, Depends(principal)]) -> ApiKey:
    if not key.admin:
        raise HTTPException(403, "this needs an admin key of the tenant (gaitplan create-key TENANT --admin)")
    return key


Tenant = Annotated[str, Depends(tenant)]
Admin = Annotated[ApiKey, Depends(admin)]
DB = Annotated[Session, Depends(db)]
