"""The broker restarted while one job runs and another waits in its queue: a redis-server of the
test's own, without persistence (like the machine's), killed and started again. The running job
finishes on its worker; the queued one, whose message Redis forgot, is found by the reaper and
queued again; each runs once."""

from __future__ import annotations

import os
import time

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.storage import create_key

from .service_helpers import fresh_database, thesis_model
from .test_dependencies_down import own_redis  # noqa: F401  (the fixture)
from .test_service_worker import start_worker, stop_worker, wait

pytestmark = pytest.mark.slow


def test_jobs_survive_a_broker_restart(tmp_path_factory, own_redis, caplog):  # noqa: F811
    port, procs, start = own_redis
    url = fresh_database("sqlite", tmp_path_factory)
    broker = f"redis://127.0.0.1:{port}/0"
    env = {**os.environ, "DATABASE_URL": url, "REDIS_URL": broker, "GAITPLAN_PROGRESS_INTERVAL_S": "0.2"}
    worker = start_worker(env)
    app = create_app(Settings(DATABASE_URL=url, REDIS_URL=broker, reaper_interval_s=1.0, reaper_queued_grace_s=3.0))
    try:
        with TestClient(app) as client:
            client.headers["Authorization"] = f"Bearer {create_key(url, 'clinic-a')}"
            m = thesis_model()
            for knee in ("knee_left", "knee_right"):
                m["joints"][knee]["lower_deg"] = 22.0  # a p_pre nobody has solved: a cold solve
            for pid in ("b-1", "b-2"):
                assert client.post("/patients", json={"id": pid, "model": m}).status_code == 201
            running = client.post("/jobs", json={"type": "preop", "patient_id": "b-1"}).json()["id"]
            wait(client, running, timeout=300, until=("running",))
            queued = client.post("/jobs", json={"type": "preop", "patient_id": "b-2"}).json()["id"]
            time.sleep(0.5)
            assert client.get(f"/jobs/{queued}").json()["state"] == "queued"  # one solve per worker: it waits
            procs[0].kill()
            procs[0].wait()
            procs.append(start())  # an empty Redis: the queued job's message is gone
            a, _ = wait(client, running, timeout=600)
            b, seen = wait(client, queued, timeout=600)
            assert a["state"] == b["state"] == "succeeded", (a, b)
            assert a["attempts"] == 1 and b["attempts"] == 1  # neither ran twice
            lost = [r.getMessage() for r in caplog.records if "message was lost" in r.getMessage()]
            assert lost and queued in lost[0] and running not in " ".join(lost)  # the reaper found it
            assert client.get("/jobs", params={"state": "queued"}).json() == []
            assert client.get("/jobs", params={"state": "running"}).json() == []
    finally:
        stop_worker(worker)
