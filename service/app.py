"""The FastAPI application: patients, interventions, jobs, results. OpenAPI docs at /docs."""

from __future__ import annotations

import math
from collections.abc import Callable

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy import text

from .routes import jobs, patients, reports, solutions
from .settings import Settings, get_settings
from .storage import engine_for


def _printable(obj: object) -> object:
    """Validation errors echo the input; NaN and ∞ cannot be JSON, so they are echoed as text."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, dict):
        return {k: _printable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_printable(v) for v in obj]
    return obj


async def validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
    return JSONResponse({"detail": _printable(jsonable_encoder(exc.errors()))}, status_code=422)


def celery_enqueue(settings: Settings) -> Callable[[str], None]:
    """Send the job id (and nothing else) to the Celery queue."""
    from worker.celery_app import make_celery

    app = make_celery(settings)

    def enqueue(job_id: str) -> None:
        app.send_task("gaitplan.run_job", args=[job_id])

    return enqueue


def create_app(settings: Settings | None = None, enqueue: Callable[[str], None] | None = None) -> FastAPI:
    settings = settings or get_settings()
    app = FastAPI(
        title="gaitplan",
        version="0.1.0",
        description=(
            "What will an orthopedic operation do to the gait of a child with cerebral palsy — as planned, "
            "and in the worst case the surgery's inaccuracy allows? Register a patient model, describe the "
            "intervention and its uncertainty, submit a job, poll it, read the result. Angles in degrees "
            "(`_deg`), masses in kg, lengths in m. Authenticate with `Authorization: Bearer KEY`."
        ),
    )
    app.add_exception_handler(RequestValidationError, validation_error)
    app.state.settings = settings
    app.state.enqueue = enqueue or celery_enqueue(settings)
    app.include_router(patients.router)
    app.include_router(jobs.router)
    app.include_router(solutions.router)
    app.include_router(reports.router)

    @app.get("/health", tags=["health"])
    def health() -> dict[str, str]:
        with engine_for(settings.db_url()).connect() as c:
            c.execute(text("SELECT 1"))
        return {"status": "ok"}

    return app
