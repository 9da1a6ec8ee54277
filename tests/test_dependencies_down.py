"""The database or the job queue goes away and comes back: the API answers 503 with a reason (never
a 500) while it is down, and recovers by itself. The database is the machine's Postgres behind a
TCP relay that the test cuts; the queue is a redis-server of the test's own that it stops."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.storage import create_key

from .service_helpers import Relay, fresh_database, thesis_model


@pytest.mark.postgres
def test_the_database_goes_down_and_comes_back(tmp_path_factory):
    url = fresh_database("postgres", tmp_path_factory)
    relay = Relay(("127.0.0.1", 5432))
    relay.start()
    via = url.replace("127.0.0.1:5432", f"127.0.0.1:{relay.port}")
    key = create_key(via, "clinic-a")
    client = TestClient(create_app(Settings(DATABASE_URL=via), enqueue=lambda j: None), raise_server_exceptions=False)
    h = {"Authorization": f"Bearer {key}"}
    assert client.post("/patients", json={"id": "db-1", "model": thesis_model()}, headers=h).status_code == 201
    relay.cut()
    for method, path in (("get", "/patients"), ("get", "/patients/db-1"), ("get", "/health")):
        r = client.request(method, path, headers=h)
        assert r.status_code == 503, (path, r.status_code, r.text)
        assert "database unavailable" in r.text, r.text
        assert "5432" not in r.text and str(relay.port) not in r.text and "127.0.0.1" not in r.text  # before any key
    relay.start()
    assert client.get("/patients/db-1", headers=h).status_code == 200
    assert client.get("/health").json() == {"status": "ok"}
    relay.cut()


@pytest.mark.redis
@pytest.mark.processes
def test_the_job_queue_goes_down_and_comes_back(tmp_path_factory, own_redis):
    port, procs, start = own_redis
    url = fresh_database("sqlite", tmp_path_factory)
    key = create_key(url, "clinic-a")
    client = TestClient(create_app(Settings(DATABASE_URL=url, REDIS_URL=f"redis://127.0.0.1:{port}/0",
                                            reaper_interval_s=0)), raise_server_exceptions=False)
    h = {"Authorization": f"Bearer {key}"}
    client.post("/patients", json={"id": "q-1", "model": thesis_model()}, headers=h)
    assert client.post("/jobs", json={"type": "preop", "patient_id": "q-1"}, headers=h).status_code == 202
    procs[0].kill()
    procs[0].wait()
    r = client.get("/health")
    assert r.status_code == 503 and "queue" in r.json()["detail"] and str(port) not in r.text
    r = client.post("/jobs", json={"type": "preop", "patient_id": "q-1"}, headers=h)
    assert r.status_code == 503 and "job queue unavailable" in r.json()["detail"] and str(port) not in r.text
    failed = client.get("/jobs", params={"state": "failed"}, headers=h).json()
    assert len(failed) == 1 and "could not reach the job queue" in failed[0]["error"]  # told, not lost
    assert client.get("/patients/q-1", headers=h).status_code == 200  # the rest of the API still answers
    procs.append(start())
    assert client.get("/health").json() == {"status": "ok"}
    assert client.post("/jobs", json={"type": "preop", "patient_id": "q-1"}, headers=h).status_code == 202


def test_health_says_when_no_worker_takes_the_jobs_or_the_disk_is_full(tmp_path_factory, monkeypatch):
    """A full disk answers SELECT 1 while every write fails, and a queue that answers says nothing of the
    workers: /health is 503 naming each (an IT review found it 200 in both)."""
    import time

    from service import health, lifecycle

    url = fresh_database("sqlite", tmp_path_factory)
    key = create_key(url, "clinic-a")
    client = TestClient(create_app(Settings(DATABASE_URL=url, queued_resend_s=0.2, reaper_interval_s=0),
                                   enqueue=lambda j: None))
    h = {"Authorization": f"Bearer {key}"}
    client.post("/patients", json={"id": "h-1", "model": thesis_model()}, headers=h)
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "h-1"}, headers=h).json()["id"]
    assert client.get("/health").json() == {"status": "ok"}  # queued only just now
    time.sleep(0.4)
    r = client.get("/health")
    assert r.status_code == 503 and "is a worker up?" in r.json()["detail"]["workers"]
    assert isinstance(lifecycle.start(url, lifecycle.Unit(jid), lease_s=60), lifecycle.Started)
    assert client.get("/health").json() == {"status": "ok"}  # one is running: a worker is up, just busy
    monkeypatch.setattr(health, "MIN_FREE_BYTES", 2**62)
    r = client.get("/health")
    assert r.status_code == 503 and "MB free beside the database" in r.json()["detail"]["disk"]
