"""Security headers on every response: no sniffing, no framing, no referrer (a signed link's
token is in its URL), no caching of patient data, and a Content Security Policy that lets the
report load nothing at all (its images and styles are inline) and the API docs only their own
assets (served by this app, service/docs.py)."""

from __future__ import annotations

import logging

from starlette.types import ASGIApp, Message, Receive, Scope, Send

log = logging.getLogger("gaitplan.api")

REPORT_CSP = ("default-src 'none'; style-src 'unsafe-inline'; img-src data:; frame-ancestors 'none'; "
              "base-uri 'none'; form-action 'none'")
"""The report page: inline CSS and SVG, no script, no request of its own."""
DOCS_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data:; worker-src 'self' blob:; frame-ancestors 'none'; base-uri 'none'; "
            "form-action 'none'")
"""Swagger UI and ReDoc: their own bundled scripts and the inline call that starts them."""
DOCS = ("/docs", "/redoc", "/docs/oauth2-redirect")
STATIC = "/static/"

COMMON = [
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"cross-origin-resource-policy", b"same-origin"),
]


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        path: str = scope["path"]
        static = path.startswith(STATIC)
        csp = DOCS_CSP if path in DOCS or static else REPORT_CSP
        cache = b"public, max-age=86400" if static else b"no-store"

        started = False

        async def with_headers(msg: Message) -> None:
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
                have = {k.lower() for k, _ in msg.get("headers", [])}
                extra = [(k, v) for k, v in [*COMMON, (b"content-security-policy", csp.encode()),
                                             (b"cache-control", cache)] if k not in have]
                msg = {**msg, "headers": [*msg.get("headers", []), *extra]}
            await send(msg)

        try:
            await self.app(scope, receive, with_headers)
        except Exception:  # answered here, with the headers (Starlette's own 500 sits outside)
            log.exception("unhandled error on %s %s", scope.get("method"), path)
            if started:
                raise
            body = b'{"detail": "internal error (logged by the service)"}'
            await with_headers({"type": "http.response.start", "status": 500, "headers": [
                (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
            await send({"type": "http.response.body", "body": body})
