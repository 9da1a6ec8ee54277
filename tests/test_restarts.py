"""Restarts under a real worker. The broker: a redis-server of the test's own, without
persistence (like the machine's), killed and started again while one job runs and another waits.
The database: the machine's Postgres behind a TCP relay that is cut for a few seconds while a
worker writes. No job is lost, none runs twice at once, none is left hanging."""

from __future__ import annotations

import os
import time

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.storage import create_key

from .service_helpers import Relay, fresh_database, start_worker, stop_worker, thesis_model, wait

pytestmark = [pytest.mark.slow, pytest.mark.redis, pytest.mark.processes]

LEASE_S = 6.0
"""The workers' lease here: a job left running on no worker is queued again after this, not after
the minute of the default (the relay is cut for half of it)."""
COLD_P_PRE_DEG = 26.0
"""Both knees' p_pre of a patient nobody has solved: a cold solve long enough to restart something
under it, and measured so (docs/testing.md: cold starts vary tenfold between nearby p_pre)."""


def test_jobs_survive_a_broker_restart(tmp_path_factory, own_redis, caplog):
    port, procs, start = own_redis
    url = fresh_database("sqlite", tmp_path_factory)
    broker = f"redis://127.0.0.1:{port}/0"
    env = {**os.environ, "DATABASE_URL": url, "REDIS_URL": broker, "GAITPLAN_PROGRESS_INTERVAL_S": "0.2"}
    worker = start_worker(env)
    app = create_app(Settings(DATABASE_URL=url, REDIS_URL=broker, reaper_interval_s=1.0, queued_resend_s=3.0))
    try:
        with TestClient(app) as client:
            client.headers["Authorization"] = f"Bearer {create_key(url, 'clinic-a')}"
            m = thesis_model()
            for knee in ("knee_left", "knee_right"):
                m["joints"][knee]["lower_deg"] = COLD_P_PRE_DEG
            for pid in ("b-1", "b-2"):
                assert client.post("/patients", json={"id": pid, "model": m}).status_code == 201
            running = client.post("/jobs", json={"type": "preop", "patient_id": "b-1"}).json()["id"]
            wait(client, running, timeout=300, until=("running",))
            queued = client.post("/jobs", json={"type": "preop", "patient_id": "b-2"}).json()["id"]
            time.sleep(0.5)
            assert client.get(f"/jobs/{queued}").json()["state"] == "queued"  # one solve per worker: it waits
            killed_at = time.time()
            procs[0].kill()
            procs[0].wait()
            procs.append(start())  # an empty Redis: the queued job's message is gone
            a, _ = wait(client, running, timeout=600)
            b, seen = wait(client, queued, timeout=600)
            assert a["state"] == b["state"] == "succeeded", (a, b)
            assert a["attempts"] == 1 and b["attempts"] == 1  # neither ran twice
            # The reaper found the message the new broker lacked. (The running job's own message may
            # have been sent again before the kill, if the worker took over 3 s to pick it up: a
            # worker starts a job once whatever the number of messages, as the attempts show.)
            lost = [r.getMessage() for r in caplog.records
                    if "message is sent again" in r.getMessage() and r.created >= killed_at]
            assert lost and queued in lost[0] and running not in " ".join(lost)
            assert client.get("/jobs", params={"state": "queued"}).json() == []
            assert client.get("/jobs", params={"state": "running"}).json() == []
    finally:
        stop_worker(worker)


@pytest.mark.postgres
def test_a_job_survives_the_database_going_away_while_its_worker_writes(tmp_path_factory, own_redis):
    port, _, _ = own_redis
    url = fresh_database("postgres", tmp_path_factory)
    relay = Relay(("127.0.0.1", 5432))
    relay.start()
    via = url.replace("127.0.0.1:5432", f"127.0.0.1:{relay.port}")
    broker = f"redis://127.0.0.1:{port}/0"
    env = {**os.environ, "DATABASE_URL": via, "REDIS_URL": broker, "GAITPLAN_PROGRESS_INTERVAL_S": "0.1",
           "GAITPLAN_LEASE_S": str(LEASE_S)}
    worker = start_worker(env)
    app = create_app(Settings(DATABASE_URL=via, REDIS_URL=broker, reaper_interval_s=1.0, queued_resend_s=3.0,
                              lease_s=LEASE_S))
    try:
        with TestClient(app, raise_server_exceptions=False) as client:
            client.headers["Authorization"] = f"Bearer {create_key(via, 'clinic-a')}"
            m = thesis_model()
            for knee in ("knee_left", "knee_right"):
                m["joints"][knee]["lower_deg"] = COLD_P_PRE_DEG  # a cold solve, then the homotopy to 18°
            assert client.post("/patients", json={"id": "d-1", "model": m}).status_code == 201
            jid = client.post("/jobs", json={"type": "predict", "patient_id": "d-1", "intervention_id":
                              client.post("/patients/d-1/interventions", json={
                                  "p_nominal_deg": [18.0, 18.0], "box_deg": [[17.0, 19.0], [17.0, 19.0]]}
                              ).json()["id"]}).json()["id"]
            t0 = time.time()
            while "homotopy" not in (client.get(f"/jobs/{jid}").json()["progress"].get("message") or ""):
                assert time.time() - t0 < 300
                time.sleep(0.1)
            relay.cut()  # the worker's next progress write fails
            assert client.get(f"/jobs/{jid}").status_code == 503
            time.sleep(3.0)
            relay.start()
            job, _ = wait(client, jid, timeout=600)
            # The worker's write failed, so did its attempt to record the failure: the job stayed
            # running on no worker, and the reaper queued it again; the second attempt resumed.
            assert job["state"] == "succeeded" and job["attempts"] == 2, job
            roles = [s["role"] for s in client.get(f"/jobs/{jid}/solutions").json()]
            assert roles.count("nominal") == 1 and roles.count("preop") == 1
            assert client.get("/jobs", params={"state": "running"}).json() == []
    finally:
        stop_worker(worker)
        relay.cut()
