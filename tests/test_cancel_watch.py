"""A cancelled job whose solver does not come back to a step (one long IPOPT solve, as the classical
OCP (6.7)): past the grace its job is marked cancelled and the worker process is ended
(worker/cancel_watch.py), so an erasure waiting for it is not held for an hour."""

from __future__ import annotations

import threading
import time

from fastapi.testclient import TestClient

from service.app import create_app
from service.models import Job
from service.settings import Settings
from service.storage import create_key, session_scope
from worker import runner

from .service_helpers import fresh_database, intervention, thesis_model


def test_a_cancel_the_solver_does_not_see_ends_the_job_and_its_process(tmp_path_factory, monkeypatch):
    url = fresh_database("sqlite", tmp_path_factory)
    queued: list[str] = []
    settings = Settings(DATABASE_URL=url, lease_s=0.4, cancel_grace_s=0.5)
    client = TestClient(create_app(settings, enqueue=queued.append))
    client.headers["Authorization"] = f"Bearer {create_key(url, 'clinic-a')}"
    assert client.post("/patients", json={"id": "w-1", "model": thesis_model()}).status_code == 201
    iv = client.post("/patients/w-1/interventions", json=intervention()).json()["id"]
    jid = client.post("/jobs", json={"type": "classical", "patient_id": "w-1", "intervention_id": iv}).json()["id"]
    inside, stopped = threading.Event(), threading.Event()

    def one_long_solve(job: Job, ctx: object) -> None:  # stands in for IPOPT: no step, no cancel check
        inside.set()
        stopped.wait(30)  # a real process ends here; this thread returns as a cancelled job would
        raise runner.JobCancelled

    monkeypatch.setattr(runner, "_run", one_long_solve)
    worker = threading.Thread(target=runner.run_job, args=(jid, settings), kwargs={"hard_stop": stopped.set},
                              daemon=True)
    worker.start()
    assert inside.wait(10)
    assert client.get(f"/jobs/{jid}").json()["state"] == "running"
    t0 = time.monotonic()
    assert client.delete(f"/jobs/{jid}").status_code in (200, 202)
    assert stopped.wait(10), "the process was not ended"
    waited = time.monotonic() - t0
    assert settings.cancel_grace_s <= waited < settings.cancel_grace_s + 3
    job = client.get(f"/jobs/{jid}").json()
    assert job["state"] == "cancelled", job
    assert client.delete("/patients/w-1").status_code == 204  # the erasure no longer waits
    worker.join(10)


def test_a_job_that_is_not_cancelled_is_left_alone(tmp_path_factory):
    from worker.cancel_watch import CancelWatch

    url = fresh_database("sqlite", tmp_path_factory)
    client = TestClient(create_app(Settings(DATABASE_URL=url), enqueue=lambda _: None))
    client.headers["Authorization"] = f"Bearer {create_key(url, 'clinic-a')}"
    client.post("/patients", json={"id": "w-2", "model": thesis_model()})
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "w-2"}).json()["id"]
    stopped = threading.Event()
    with CancelWatch(url, jid, 0.05, 0.1, stopped.set):
        assert not stopped.wait(0.6)
        with session_scope(url) as s:
            s.get(Job, jid).cancel_requested = True
        assert stopped.wait(2)


def test_a_job_that_stops_at_its_step_keeps_its_process(tmp_path_factory, monkeypatch):
    """The usual cancel, seen at the job's next step before the grace ends: the job is cancelled by its
    own run and the watch, which ended with it, never stops the process (it would kill the next task)."""
    url = fresh_database("sqlite", tmp_path_factory)
    settings = Settings(DATABASE_URL=url, lease_s=0.4, cancel_grace_s=0.6)
    client = TestClient(create_app(settings, enqueue=lambda _: None))
    client.headers["Authorization"] = f"Bearer {create_key(url, 'clinic-a')}"
    client.post("/patients", json={"id": "w-3", "model": thesis_model()})
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "w-3"}).json()["id"]
    inside = threading.Event()

    def a_step_that_sees_the_cancel(job: Job, ctx: runner.JobContext) -> None:
        inside.set()
        while not ctx.is_cancelled():
            time.sleep(0.05)
        raise runner.JobCancelled

    monkeypatch.setattr(runner, "_run", a_step_that_sees_the_cancel)
    stopped = threading.Event()
    worker = threading.Thread(target=runner.run_job, args=(jid, settings), kwargs={"hard_stop": stopped.set},
                              daemon=True)
    worker.start()
    assert inside.wait(10)
    client.delete(f"/jobs/{jid}")
    worker.join(10)
    assert client.get(f"/jobs/{jid}").json()["state"] == "cancelled"
    assert not stopped.wait(settings.cancel_grace_s * 3)
