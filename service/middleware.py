"""ASGI middleware: a request-body size limit, and the audit log of every authenticated request."""

from __future__ import annotations

import json
from typing import Any

from sqlalchemy.exc import SQLAlchemyError
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .models import AuditEvent
from .storage import session_scope

ACTIONS = {"POST": "create", "GET": "read", "HEAD": "read", "PUT": "update", "PATCH": "update", "DELETE": "delete"}


class BodyLimit:
    """413 with a JSON reason when a body is over ``max_bytes`` (by Content-Length, or as it streams)."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.max_bytes):
            return await self._refuse(send)
        seen, started = 0, False

        async def counted() -> Message:
            nonlocal seen
            msg = await receive()
            seen += len(msg.get("body", b""))
            if seen > self.max_bytes:
                raise _TooLarge
            return msg

        async def tracked(msg: Message) -> None:
            nonlocal started
            started = started or msg["type"] == "http.response.start"
            await send(msg)

        try:
            await self.app(scope, counted, tracked)
        except _TooLarge:
            if not started:
                await self._refuse(send)

    async def _refuse(self, send: Send) -> None:
        body = json.dumps({"detail": f"request body over the limit of {self.max_bytes} bytes "
                                     "(GAITPLAN_MAX_BODY_BYTES)"}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


class _TooLarge(Exception):
    pass


def audit_writer(db_url: str):
    """An ``http`` middleware that writes one audit row per request whose key (or signed link) was
    checked: tenant, key id, action, route template, path ids, status, time. If the row cannot be
    written the answer is a 503 instead: nothing is served unaudited."""

    def write(row: dict[str, Any]) -> None:
        with session_scope(db_url) as s:
            s.add(AuditEvent(**row))

    async def middleware(request: Request, call_next: Any) -> Any:
        response = await call_next(request)
        who = getattr(request.state, "audit", None)
        if who is not None:
            route = request.scope.get("route")
            try:
                await run_in_threadpool(write, {
                    "tenant_id": who[0], "key_id": who[1],
                    "action": ACTIONS.get(request.method, request.method.lower()),
                    "route": getattr(route, "path", request.url.path)[:200],
                    "resource_ids": dict(request.path_params), "status": response.status_code})
            except SQLAlchemyError as e:  # no unaudited access: the answer is withheld, not sent
                reason = str(getattr(e, "orig", None) or e).strip().splitlines()[0][:300]
                return JSONResponse({"detail": f"database unavailable (audit log): {reason}"}, status_code=503,
                                    headers={"Retry-After": "5"})
        return response

    return middleware
