"""Authentication before anything else: the API key is checked before the body is read, so a
request without a valid key is a 401 whatever its body (and costs no parsing). Failed attempts are
recorded (never the key itself) and, beyond ``max_auth_failures`` from one client within
``auth_failure_window_s``, that client is refused with 429 until the window has passed.

The signed report links (service/reports/links.py) are the one other way in: a request to a
report or its ZIP with a ``token`` and no key goes on to the route, which checks the token and
reports a bad one here (``fail``)."""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from collections import deque
from dataclasses import dataclass
from urllib.parse import parse_qs

from fastapi.concurrency import run_in_threadpool
from sqlalchemy import insert
from sqlalchemy.exc import InterfaceError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.types import ASGIApp, Receive, Scope, Send

from .error_words import logged_reason
from .models import AuthFailure, now
from .params import kept_path
from .storage import engine_for, key_row, sessions

log = logging.getLogger("gaitplan.auth")
OPEN = ("/health", "/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc")
OPEN_PREFIX = "/static/"
LINKED = re.compile(r"^/jobs/[^/]+/(report|export\.zip)$")
"""Routes a signed link opens (the route checks the token)."""


@dataclass(frozen=True)
class Principal:
    """Who a request is: a tenant's key (``key_id`` 0 is a signed link)."""

    tenant: str
    key_id: int
    admin: bool


class FailedAttempts:
    """Failed authentications per client in a sliding window, in this API process (each process
    of a multi-process service counts its own), and their rows in ``auth_failures``."""

    MAX_CLIENTS = 10_000
    """Clients tracked at once; beyond it those with no recent failure are forgotten."""

    def __init__(self, db_url: str, limit: int, window_s: float) -> None:
        self.db_url, self.limit, self.window_s = db_url, limit, window_s
        self.seen: dict[str, deque[float]] = {}
        self.quiet: dict[tuple[str, str], float] = {}
        """(client, reason) → when its last row was written, for the failures that are not
        guesses (a missing key, a 429): at most one row per window each, so no flood of rows."""
        self.lock = threading.Lock()

    def _recent(self, client: str, t: float) -> deque[float]:
        q = self.seen.setdefault(client, deque())
        while q and q[0] <= t - self.window_s:
            q.popleft()
        return q

    def _forget(self, t: float) -> None:
        for c in [c for c, q in self.seen.items() if not q or q[-1] <= t - self.window_s]:
            del self.seen[c]
        for k in [k for k, v in self.quiet.items() if v <= t - self.window_s]:
            del self.quiet[k]

    def retry_after(self, client: str) -> int | None:
        """Seconds until ``client`` may try again, or None if it is not blocked."""
        t = time.monotonic()
        with self.lock:
            q = self._recent(client, t)
            if len(q) < self.limit:
                if not q:
                    self.seen.pop(client, None)
                return None
            return max(1, int(q[-self.limit] + self.window_s - t) + 1)

    def record(self, client: str, method: str, path: str, reason: str, tenant: str | None = None,
               guess: bool = True) -> None:
        """Write the failure's row (a database that is down only loses the row) and, if it was a
        guess (a wrong key or link, not a missing one), count it towards the limit."""
        t = time.monotonic()
        path = kept_path(path)
        with self.lock:
            if len(self.seen) > self.MAX_CLIENTS or len(self.quiet) > self.MAX_CLIENTS:
                self._forget(t)
            if guess:
                self._recent(client, t).append(t)
            elif t - self.quiet.get((client, reason), -1e18) < self.window_s:
                return
            else:
                self.quiet[(client, reason)] = t
        log.warning("authentication failed: %s %s from %s: %s", method, path[:200], client, reason)
        try:
            with engine_for(self.db_url).begin() as c:
                c.execute(insert(AuthFailure), [{"client": client[:64], "method": method[:8], "path": path[:200],
                                                 "reason": reason[:64], "tenant_id": tenant, "at": now()}])
        except Exception as e:
            log.error("auth failure not recorded: %s", str(e).splitlines()[0][:300])


def client_of(scope: Scope) -> str:
    c = scope.get("client")
    return str(c[0]) if c else "unknown"


def _preflight(scope: Scope) -> bool:
    """A CORS preflight (browsers send it without credentials; CORSMiddleware answers it)."""
    headers = dict(scope["headers"])
    return scope["method"] == "OPTIONS" and b"origin" in headers and b"access-control-request-method" in headers


async def refuse(send: Send, status: int, detail: str, headers: dict[str, str]) -> None:
    body = json.dumps({"detail": detail}).encode()
    hs = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
          *((k.lower().encode(), v.encode()) for k, v in headers.items())]
    await send({"type": "http.response.start", "status": status, "headers": hs})
    await send({"type": "http.response.body", "body": body})


class Authenticate:
    """ASGI middleware: the key's tenant on ``scope['state']['principal']`` (and the audit
    log's who, ``scope['state']['audit']``), or a 401/429 before the route sees the request."""

    def __init__(self, app: ASGIApp, db_url: str, attempts: FailedAttempts) -> None:
        self.app, self.db_url, self.attempts = app, db_url, attempts

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] != "http" or path in OPEN or path.startswith(OPEN_PREFIX) or _preflight(scope):
            return await self.app(scope, receive, send)
        client, method = client_of(scope), scope["method"]
        wait = self.attempts.retry_after(client)
        if wait is not None:
            await run_in_threadpool(self.attempts.record, client, method, path, "rate limited", None, False)
            return await refuse(send, 429, f"too many failed authentications from {client}; retry in {wait} s",
                                {"Retry-After": str(wait)})
        auth = dict(scope["headers"]).get(b"authorization")
        if auth is None or not auth.strip():  # an empty header is no header (a browser's link)
            if LINKED.match(path) and "token" in parse_qs(scope.get("query_string", b"").decode("latin-1")):
                return await self.app(scope, receive, send)
            return await self._fail(send, client, method, path, "missing API key",
                                    "missing API key (Authorization: Bearer KEY)")
        scheme, _, key = auth.decode("latin-1").partition(" ")
        if scheme.lower() != "bearer" or not key.strip():
            return await self._fail(send, client, method, path, "missing API key",
                                    "missing API key (Authorization: Bearer KEY)")
        try:
            who = await run_in_threadpool(self._lookup, key.strip())
        except (OperationalError, InterfaceError, PoolTimeout) as e:  # as the routes answer it (app.py)
            return await refuse(send, 503, logged_reason("database", e), {"Retry-After": "5"})
        if who is None:
            return await self._fail(send, client, method, path, "invalid or revoked key", "invalid or revoked API key")
        state = scope.setdefault("state", {})
        state["principal"], state["audit"] = who, (who.tenant, who.key_id)
        await self.app(scope, receive, send)

    def _lookup(self, key: str) -> Principal | None:
        with sessions(self.db_url)() as s:
            row = key_row(s, key)
            return Principal(row.tenant_id, row.id, row.admin) if row is not None else None

    async def _fail(self, send: Send, client: str, method: str, path: str, reason: str, detail: str) -> None:
        await run_in_threadpool(self.attempts.record, client, method, path, reason, None, reason != "missing API key")
        await refuse(send, 401, detail, {"WWW-Authenticate": "Bearer"})
