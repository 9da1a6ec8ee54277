"""The FastAPI application: patients, interventions, jobs, results. OpenAPI docs at /docs."""

from __future__ import annotations

import math
import threading
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

import anyio.to_thread
from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse, Response
from sqlalchemy import text
from sqlalchemy.exc import InterfaceError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.formparsers import MultiPartParser

from . import retention
from .authenticate import Authenticate, FailedAttempts
from .docs import mount_docs
from .error_words import logged_reason
from .headers import SecurityHeaders
from .health import unattended
from .job_request import UnreadableRequest
from .job_types import JOB_TYPE_NAMES
from .lifecycle import Unit
from .middleware import AuditLog, BodyLimit
from .reaper import Reaper
from .routes import admin, gaits, jobs, patients, reports, solutions
from .settings import Settings, get_settings
from .storage import engine_for


def _printable(obj: object, depth: int = 0) -> object:
    """Validation errors echo the input: NaN and ∞ as text (JSON has neither), long strings and
    arrays cut short, deep nesting elided, so that an error is never bigger than what it names."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, str):
        obj = obj.encode("utf-8", "backslashreplace").decode("utf-8")  # a lone surrogate as its escape
    if isinstance(obj, str) and len(obj) > 200:
        return obj[:200] + f"… ({len(obj)} characters)"
    if depth > 8 and isinstance(obj, (dict, list, tuple)):
        return "…"
    if isinstance(obj, dict):
        items = list(obj.items())
        out = {k: _printable(v, depth + 1) for k, v in items[:50]}
        return out | ({"…": f"{len(items) - 50} more keys"} if len(items) > 50 else {})
    if isinstance(obj, (list, tuple)):
        more = [f"… {len(obj) - 20} more items"] if len(obj) > 20 else []
        return [_printable(v, depth + 1) for v in obj[:20]] + more
    return obj


def _untagged(err: dict) -> dict:
    """A job body's error without the union's tag in ``loc`` (body.options.x, not
    body.sweep.options.x): the tag is the body's own ``type``."""
    loc = list(err.get("loc", ()))
    if len(loc) > 2 and loc[0] == "body" and loc[1] in JOB_TYPE_NAMES:
        err = {**err, "loc": [loc[0], *loc[2:]]}
    return err


async def validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
    """A part named ``file`` that is no file is echoed without its content (a recording names its subject)."""
    errors = [_untagged(e) for e in jsonable_encoder(exc.errors())]
    errors = [{**e, "input": None} if list(e.get("loc", ()))[:2] == ["body", "file"] else e for e in errors]
    return JSONResponse({"detail": _printable(errors)}, status_code=422)


async def http_error(request: Request, exc: StarletteHTTPException) -> Response:
    """FastAPI's own handler, with a reason for the body it could not parse (a RecursionError on
    deeply nested JSON surfaces as a bare 'error parsing the body')."""
    if exc.status_code == 400 and exc.detail == "There was an error parsing the body":
        exc = StarletteHTTPException(400, "body: could not be parsed (malformed, or JSON nested too deeply)")
    return await http_exception_handler(request, exc)


async def unreadable_request(_: Request, exc: UnreadableRequest) -> JSONResponse:
    """A job row the service cannot read: 409 saying so (never a 500), the row left as it is."""
    return JSONResponse({"detail": str(exc)}, status_code=409)


async def dependency_down(_: Request, exc: Exception) -> JSONResponse:
    """The database cannot be reached: 503, never a 500 (the client retries)."""
    return JSONResponse({"detail": logged_reason("database", exc)}, status_code=503, headers={"Retry-After": "5"})


class CeleryQueue:
    """Send the job id (and nothing else; a part also its number) to the Celery queue."""

    def __init__(self, settings: Settings) -> None:
        from worker.celery_app import make_celery

        self.app = make_celery(settings)

    def __call__(self, job_id: str) -> None:
        self.app.send_task("gaitplan.run_job", args=[job_id])

    def send(self, unit: Unit) -> None:
        if unit.part is None:
            self(unit.job_id)
        else:
            self.app.send_task("gaitplan.run_part", args=[unit.job_id, unit.part])

    def ping(self) -> None:
        with self.app.connection_for_write() as c:
            c.ensure_connection(max_retries=1, timeout=2)


def create_app(settings: Settings | None = None, enqueue: Callable[[str], None] | None = None) -> FastAPI:
    """The API; with no ``enqueue`` given, jobs go to Celery and the reaper (service/reaper.py)
    runs in this process every ``reaper_interval_s``."""
    settings = settings or get_settings()
    queue = CeleryQueue(settings) if enqueue is None else None

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.api_threads
        stop = threading.Event()
        if queue is not None and settings.reaper_interval_s > 0:
            from worker.fanout import join

            reaper = Reaper(settings.db_url(), queue.send, lambda job_id: join(job_id, settings.db_url()),
                            settings.lease_s, settings.queued_resend_s)
            threading.Thread(target=reaper.run_every, args=(settings.reaper_interval_s, stop), daemon=True,
                             name="gaitplan-reaper").start()
        threading.Thread(target=retention.run_every, args=(settings.db_url(), settings.auth_failure_retention_days,
                                                           settings.audit_retention_days, stop),
                         daemon=True, name="gaitplan-retention").start()
        yield
        stop.set()

    app = FastAPI(
        title="gaitplan",
        version="0.1.0",
        description=(
            "What will an orthopedic operation do to the gait of a child with cerebral palsy — as planned, "
            "and in the worst case the surgery's inaccuracy allows? Register a patient model, describe the "
            "intervention and its uncertainty, submit a job, poll it, read the result. Angles in degrees "
            "(`_deg`), masses in kg, lengths in m. Authenticate with `Authorization: Bearer KEY`."
        ),
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    mount_docs(app)
    # FastAPI's decorator registers them as add_exception_handler would; unlike Starlette's
    # add_exception_handler its type accepts a handler of one exception class.
    app.exception_handler(RequestValidationError)(validation_error)
    app.exception_handler(StarletteHTTPException)(http_error)
    app.exception_handler(UnreadableRequest)(unreadable_request)
    app.add_exception_handler(OperationalError, dependency_down)
    app.add_exception_handler(InterfaceError, dependency_down)
    app.add_exception_handler(PoolTimeout, dependency_down)
    app.state.settings = settings
    app.state.enqueue = enqueue or queue
    app.include_router(patients.router)
    app.include_router(gaits.router)
    app.include_router(jobs.router)
    app.include_router(solutions.router)
    app.include_router(reports.router)
    app.include_router(admin.router)
    # Outermost last: headers on every answer; CORS; the key checked before the body is read;
    # the audit row of every authenticated request (400/413/422 included); the body limit.
    app.state.auth_attempts = FailedAttempts(settings.db_url(), settings.max_auth_failures,
                                             settings.auth_failure_window_s)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes, max_upload_bytes=settings.max_upload_bytes)
    # An upload stays in memory up to the body limit: Starlette spools a part past 1 MB to an
    # unnamed file in /tmp, whose blocks keep a recording (and a C3D's subject) after it is closed.
    MultiPartParser.spool_max_size = max(MultiPartParser.spool_max_size, settings.max_upload_bytes)
    app.add_middleware(AuditLog, db_url=settings.db_url())
    app.add_middleware(Authenticate, db_url=settings.db_url(), attempts=app.state.auth_attempts)
    if settings.cors_origins:  # closed unless origins are named
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"],
                           allow_headers=["Authorization", "Content-Type", "Idempotency-Key"])
    app.add_middleware(SecurityHeaders)

    @app.api_route("/health", methods=["GET", "HEAD"], tags=["health"])
    def health() -> JSONResponse:
        """200 when the database (and the job queue, under Celery) answer, a SQLite file's disk has room
        and queued jobs are being taken; 503 naming what is wrong."""
        down = {}
        try:
            with engine_for(settings.db_url()).connect() as c:
                c.execute(text("SELECT 1"))
        except Exception as e:
            down["database"] = logged_reason("database", e)
        if queue is not None:
            try:
                queue.ping()
            except Exception as e:
                down["queue"] = logged_reason("job queue", e)
        if "database" not in down:
            down |= unattended(settings)
        if down:
            return JSONResponse({"status": "unavailable", "detail": down}, status_code=503)
        return JSONResponse({"status": "ok"})

    return app
