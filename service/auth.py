"""The route's view of the caller: the tenant whose key service/authenticate.py checked (on every
request, before the body is read; no cache, so a revoked key is refused at once).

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

from .authenticate import Principal
from .storage import sessions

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


def principal(request: Request, creds: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]) -> Principal:
    """The caller, as service/authenticate.py found it before the route ran (``creds`` is here
    for the OpenAPI schema's security scheme)."""
    who = getattr(request.state, "principal", None)
    if who is None:
        raise HTTPException(401, "missing API key (Authorization: Bearer KEY)", {"WWW-Authenticate": "Bearer"})
    return who


async def tenant(key: Annotated[Principal, Depends(principal)]) -> str:
    return key.tenant


async def admin(key: Annotated[Principal, Depends(principal)]) -> Principal:
    if not key.admin:
        raise HTTPException(403, "this needs an admin key of the tenant (gaitplan create-key TENANT --admin)")
    return key


Tenant = Annotated[str, Depends(tenant)]
Admin = Annotated[Principal, Depends(admin)]
DB = Annotated[Session, Depends(db)]
