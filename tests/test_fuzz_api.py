"""Schemathesis against the app's own OpenAPI schema: every operation, generated valid and invalid
requests (NUL bytes included) with a real key, on SQLite and on Postgres; no 5xx, and every 4xx
is JSON whose ``detail`` names the problem."""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode

from service.app import create_app
from service.settings import Settings
from service.storage import create_key, migrate

from .service_helpers import POSTGRES_URL, REDIS_URL, reset_postgres

pytestmark = pytest.mark.slow  # about half a minute per database: not a solver, but not fast either
EXAMPLES = 35
"""Per operation and generation mode (valid, invalid): about 1500 requests per database."""


def fuzz(url: str) -> dict[str, int]:
    migrate(url)
    key = create_key(url, "fuzz-clinic")
    app = create_app(Settings(DATABASE_URL=url, REDIS_URL=REDIS_URL), enqueue=lambda job_id: None)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    schema.config.generation.update(allow_x00=True)
    seen: dict[str, int] = {}
    for op in (r.ok() for r in schema.get_all_operations()):
        label = op.label
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            @settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), database=None)
            @given(case=op.as_strategy(generation_mode=mode))
            def run(case):
                r = case.call(headers={"Authorization": f"Bearer {key}"})
                seen[case.operation.label] = seen.get(case.operation.label, 0) + 1
                assert r.status_code < 500, (case.method, case.formatted_path, r.status_code, r.text[:500])
                if 400 <= r.status_code < 500:
                    body = r.json()
                    assert isinstance(body, dict) and body.get("detail"), (case.method, case.path, r.text[:500])

            try:
                run()
            except Unsatisfiable:  # nothing invalid to send: an operation without parameters or body
                assert mode is GenerationMode.NEGATIVE, label
    return seen


def test_sqlite(tmp_path):
    seen = fuzz(f"sqlite:///{tmp_path / 'fuzz.db'}")
    assert len(seen) >= 20 and sum(seen.values()) >= 1000, seen


@pytest.mark.postgres
def test_postgres():
    reset_postgres(POSTGRES_URL)
    try:
        seen = fuzz(POSTGRES_URL)
    finally:
        reset_postgres(POSTGRES_URL)
    assert len(seen) >= 20 and sum(seen.values()) >= 1000, seen
