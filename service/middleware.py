"""ASGI middleware: a request-body size limit, and the audit log of every authenticated request."""

from __future__ import annotations

import atexit
import json
import logging
import re
import threading
from typing import Any

from fastapi import HTTPException
from sqlalchemy import insert
from sqlalchemy.exc import IntegrityError, InterfaceError, OperationalError, SQLAlchemyError
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .models import AuditEvent, now
from .params import NO_ROUTE, kept_id
from .storage import engine_for

log = logging.getLogger("gaitplan.audit")
AUDIT_LOGS: dict[str, list[AuditLog]] = {}

ACTIONS = {"POST": "create", "GET": "read", "HEAD": "read", "PUT": "update", "PATCH": "update", "DELETE": "delete"}


UPLOAD = re.compile(r"^/patients/[^/]+/gaits/?$")
"""Where a recording is uploaded: its own, larger limit (a C3D with force plates is megabytes)."""


class BodyLimit:
    """413 with a JSON reason when a body is over ``max_bytes`` (``max_upload_bytes`` for an
    upload of a measured gait), by Content-Length or as it streams."""

    def __init__(self, app: ASGIApp, max_bytes: int, max_upload_bytes: int | None = None) -> None:
        self.app, self.max_bytes = app, max_bytes
        self.max_upload_bytes = max_upload_bytes or max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        upload = scope.get("method") == "POST" and bool(UPLOAD.match(scope.get("path", "")))
        limit = self.max_upload_bytes if upload else self.max_bytes
        detail = self.detail(upload)
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > limit):
            return await self._refuse(send, detail)
        seen, started = 0, False

        async def counted() -> Message:
            nonlocal seen
            msg = await receive()
            seen += len(msg.get("body", b""))
            if seen > limit:  # an HTTPException: FastAPI's body parsing passes it on as is
                raise HTTPException(413, detail)
            return msg

        async def tracked(msg: Message) -> None:
            nonlocal started
            started = started or msg["type"] == "http.response.start"
            await send(msg)

        try:
            await self.app(scope, counted, tracked)
        except HTTPException as e:  # read outside a route's body parsing
            if e.status_code != 413 or started:
                raise
            await self._refuse(send, detail)

    def detail(self, upload: bool = False) -> str:
        if upload:
            return f"upload over the limit of {self.max_upload_bytes} bytes (GAITPLAN_MAX_UPLOAD_BYTES)"
        return f"request body over the limit of {self.max_bytes} bytes (GAITPLAN_MAX_BODY_BYTES)"

    async def _refuse(self, send: Send, detail: str) -> None:
        body = json.dumps({"detail": detail}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


def flush_audit(db_url: str) -> None:
    """Write the rows still waiting (GET /audit calls this, so it shows every request so far)."""
    for a in AUDIT_LOGS.get(db_url, []):
        try:
            a.flush()
        except SQLAlchemyError as e:  # another app's rows on the same database: not this request's
            log.warning("audit flush failed: %s", str(e).splitlines()[0])


class AuditLog:
    """One audit row per request whose key (or signed link) was checked: tenant, key id, action,
    route template, path ids, status, time. Rows are written in batches by a background thread
    every ``flush_s`` (one INSERT and one commit for all of them), so that auditing costs a
    request microseconds; a row waits at most ``flush_s`` (and is retried while the database is
    down). Pure ASGI: the response is not buffered."""

    def __init__(self, app: ASGIApp, db_url: str, flush_s: float = 0.2) -> None:
        self.app, self.db_url, self.flush_s = app, db_url, flush_s
        self.pending: list[dict[str, Any]] = []
        self.lock = threading.Lock()
        self.writing = threading.Lock()
        """Held for a whole flush, so that GET /audit's flush waits for rows the background thread
        has taken but not yet committed (it used to read the table without them)."""
        self.wake = threading.Event()
        threading.Thread(target=self._flusher, daemon=True, name="gaitplan-audit").start()
        atexit.register(self._last_flush)
        AUDIT_LOGS.setdefault(db_url, []).append(self)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        status = {"code": 500}

        async def tracked(msg: Message) -> None:
            if msg["type"] == "http.response.start":
                status["code"] = msg["status"]
            await send(msg)

        try:
            await self.app(scope, receive, tracked)
        finally:
            who = scope.get("state", {}).get("audit")
            if who is not None:
                route = scope.get("route")
                with self.lock:
                    self.pending.append({
                        "tenant_id": who[0], "key_id": who[1], "action": ACTIONS.get(scope["method"], "other"),
                        "route": getattr(route, "path", NO_ROUTE)[:200],
                        "resource_ids": {str(k)[:64]: kept_id(v) for k, v in scope.get("path_params", {}).items()},
                        "status": status["code"], "at": now()})

    def flush(self) -> None:
        with self.writing:
            self._write_pending()

    def _write_pending(self) -> None:
        with self.lock:
            rows, self.pending = self.pending, []
        if not rows:
            return
        try:
            with engine_for(self.db_url).begin() as c:
                c.execute(insert(AuditEvent), rows)
        except IntegrityError:  # rows no database will take (their tenant is gone): one at a time
            self._one_by_one(rows)
        except (OperationalError, InterfaceError):
            with self.lock:  # the database is down: keep them for the next flush
                self.pending[:0] = rows
            raise
        except SQLAlchemyError as e:  # no audit table (a database reset under us): nothing to retry
            log.error("%d audit rows dropped: %s", len(rows), str(e).splitlines()[0])

    def _one_by_one(self, rows: list[dict[str, Any]]) -> None:
        dropped = 0
        for row in rows:
            try:
                with engine_for(self.db_url).begin() as c:
                    c.execute(insert(AuditEvent), [row])
            except IntegrityError:
                dropped += 1
        if dropped:
            log.error("%d audit rows refused by the database (integrity) and dropped", dropped)

    def _last_flush(self) -> None:
        try:
            self.flush()
        except Exception as e:
            log.warning("%d audit rows could not be written at exit: %s", len(self.pending), str(e).splitlines()[0])

    def _flusher(self) -> None:
        while True:
            self.wake.wait(self.flush_s)
            try:
                self.flush()
            except Exception as e:
                log.warning("audit rows not written yet, kept for the next flush: %s", str(e).splitlines()[0])
