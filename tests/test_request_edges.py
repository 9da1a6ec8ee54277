"""A second probe of the API's edges, each finding a regression test on SQLite and Postgres: JSON
that is not text or gives a key twice, two registrations of one pseudonym at once, times outside
what UTC can hold, the Idempotency-Key's location, cancelling a finished job, HEAD /health, a
recording too long to copy into every job, and a file part that is no file."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from service import lifecycle
from service.app import create_app
from service.models import Intervention, Job, MeasuredGaitRow, Patient
from service.settings import Settings
from service.storage import create_key, session_scope

from .gait_files import synthetic, write_csv
from .service_helpers import fresh_database, intervention, reset_postgres, thesis_model


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)], scope="module")
def svc(request, tmp_path_factory):
    url = fresh_database(request.param, tmp_path_factory)
    app = create_app(Settings(DATABASE_URL=url, max_auth_failures=10_000), enqueue=lambda _: None)
    keys = {"a": create_key(url, "clinic-a"), "admin": create_key(url, "clinic-a", admin=True)}
    with TestClient(app) as client:
        yield client, keys, url
    if request.param == "postgres":
        reset_postgres(url)


def h(key: str, **extra: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}", **extra}


def _rows(url: str) -> tuple[int, ...]:
    with session_scope(url) as s:
        return tuple(s.scalar(select(func.count()).select_from(t)) or 0
                     for t in (Patient, Intervention, Job, MeasuredGaitRow))


def _model_json() -> str:
    import json

    return json.dumps(thesis_model())


@pytest.mark.parametrize("raw, loc", [
    ('{"id": "s-1", "\\ud800": 1, "model": MODEL}', ["body", "\\ud800"]),
    ('{"id": "s-1", "exam": {"notes": "\\udfff"}}', ["body", "exam", "notes"]),
    ('{"id": "s-1", "id": "s-2", "model": MODEL}', ["body", "id"]),
    ('{"id": "s-1", "model": MODEL, "model": MODEL}', ["body", "model"]),
])
def test_json_that_is_no_text_or_gives_a_key_twice_is_a_422_naming_it(svc, raw, loc):
    client, keys, url = svc
    before = _rows(url)
    r = client.post("/patients", content=raw.replace("MODEL", _model_json()),
                    headers=h(keys["a"], **{"content-type": "application/json"}))
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == loc
    assert _rows(url) == before
    # the same in an intervention and a job body: never a 500
    for path, body in (("/patients/none/interventions", '{"assessment": "\\ud800"}'),
                       ("/jobs", '{"type": "preop", "patient_id": "x", "options": {"starts": "\\ud800"}}')):
        r = client.post(path, content=body, headers=h(keys["a"], **{"content-type": "application/json"}))
        assert r.status_code == 422 and "surrogate" in r.text, r.text


def test_one_pseudonym_registered_twice_at_once_is_one_patient_and_409s(svc):
    client, keys, url = svc
    body = {"id": "race-1", "model": thesis_model()}
    with ThreadPoolExecutor(6) as pool:
        codes = sorted(pool.map(lambda _: client.post("/patients", json=body, headers=h(keys["a"])).status_code,
                                range(6)))
    assert codes == [201] + [409] * 5


def test_audit_since_outside_utc_is_a_422_and_times_carry_their_offset(svc):
    client, keys, _ = svc
    admin = h(keys["admin"])
    for since in ("0001-01-01T00:00:00+01:00", "9999-12-31T23:59:59-01:00"):
        r = client.get("/audit", params={"since": since}, headers=admin)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "since"], r.text
    events = client.get("/audit", headers=admin).json()
    assert events and all(e["at"].endswith("Z") or e["at"].endswith("+00:00") for e in events), events[:2]


def test_the_idempotency_key_is_named_where_it_is_and_a_finished_job_is_not_cancelled(svc):
    client, keys, url = svc
    a = h(keys["a"])
    assert client.post("/patients", json={"id": "idem-1", "model": thesis_model()}, headers=a).status_code == 201
    iid = client.post("/patients/idem-1/interventions", json=intervention(), headers=a).json()["id"]
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "idem-1"},
                      headers={**a, "Idempotency-Key": "k-1"}).json()["id"]
    r = client.post("/jobs", json={"type": "predict", "patient_id": "idem-1", "intervention_id": iid},
                    headers={**a, "Idempotency-Key": "k-1"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["header", "idempotency-key"]
    unit = lifecycle.Unit(jid)
    assert isinstance(lifecycle.start(url, unit, lease_s=60), lifecycle.Started)
    assert lifecycle.finish(url, unit, lifecycle.JobState.succeeded, result={"status": "success"})
    r = client.delete(f"/jobs/{jid}", headers=a)
    assert r.status_code == 409 and "nothing to cancel" in r.text
    assert client.get(f"/jobs/{jid}", headers=a).json()["state"] == "succeeded"


def test_head_health(svc):
    client, _, _ = svc
    r = client.head("/health")
    assert r.status_code == 200 and not r.content


def test_a_recording_too_long_to_copy_into_every_job_is_refused(svc, tmp_path):
    """800 000 event times, nearly all outside a 4 s recording: every job would copy them."""
    client, keys, url = svc
    a = h(keys["a"])
    assert client.post("/patients", json={"id": "long-1", "model": thesis_model()}, headers=a).status_code == 201
    text = write_csv(synthetic(), tmp_path / "w.csv").read_text()
    many = "# Left Foot Strike: " + ", ".join(f"{5 + 0.3 * k:.1f}" for k in range(5000)) + "\n"
    before = _rows(url)
    r = client.post("/patients/long-1/gaits", headers=a, files={"file": ("w.csv", many + text, "text/csv")})
    assert r.status_code == 422 and "at most" in r.text and "events" in r.text, r.text
    assert _rows(url) == before


def test_a_file_part_that_is_no_file_is_not_echoed_and_one_upload_is_one_recording(svc, tmp_path):
    client, keys, url = svc
    assert client.post("/patients", json={"id": "part-1", "model": thesis_model()},
                       headers=h(keys["a"])).status_code == 201
    r = client.post("/patients/part-1/gaits", headers=h(keys["a"]), data={"file": "Subject: Jane Doe, born 2017"})
    assert r.status_code == 422 and "Jane" not in r.text, r.text
    text = write_csv(synthetic(), tmp_path / "w.csv").read_text()
    before = _rows(url)
    r = client.post("/patients/part-1/gaits", headers=h(keys["a"]),
                    files=[("file", (f"w{k}.csv", text, "text/csv")) for k in range(3)])
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"], r.text
    assert "one recording per upload, not 3" in r.text and _rows(url) == before
    r = client.post("/jobs", json={"type": "worst_case", "patient_id": "part-1", "intervention_id": "0" * 8,
                                   "options": {"starts": 10**30}}, headers=h(keys["a"]))
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][:3] == ["body", "options", "starts"], r.text
