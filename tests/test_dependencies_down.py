"""The database or the job queue goes away and comes back: the API answers 503 with a reason (never
a 500) while it is down, and recovers by itself. The database is the machine's Postgres behind a
TCP relay that the test cuts; the queue is a redis-server of the test's own that it stops."""

from __future__ import annotations

import shutil
import socket
import subprocess
import threading
import time

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.storage import create_key

from .service_helpers import free_port, fresh_database, thesis_model


class Relay:
    """127.0.0.1:port → target; ``cut()`` closes the listener and every open connection."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target, self.port, self.conns, self.server = target, free_port(), [], None

    def start(self) -> None:
        self.server = socket.create_server(("127.0.0.1", self.port), reuse_port=True)
        threading.Thread(target=self._accept, args=(self.server,), daemon=True).start()

    def _accept(self, server: socket.socket) -> None:
        while True:
            try:
                a, _ = server.accept()
            except OSError:
                return
            b = socket.create_connection(self.target)
            self.conns += [a, b]
            for x, y in ((a, b), (b, a)):
                threading.Thread(target=self._pipe, args=(x, y), daemon=True).start()

    @staticmethod
    def _pipe(x: socket.socket, y: socket.socket) -> None:
        try:
            while data := x.recv(65536):
                y.sendall(data)
        except OSError:
            pass
        finally:
            for s in (x, y):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def cut(self) -> None:
        try:
            self.server.shutdown(socket.SHUT_RDWR)  # wakes the blocked accept() (close alone does not)
        except OSError:
            pass
        self.server.close()
        for c in self.conns:
            try:
                c.shutdown(socket.SHUT_RDWR)
                c.close()
            except OSError:
                pass
        self.conns = []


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
        assert "database" in r.text and ("unavailable" in r.text or "refused" in r.text)
    relay.start()
    assert client.get("/patients/db-1", headers=h).status_code == 200
    assert client.get("/health").json() == {"status": "ok"}
    relay.cut()


@pytest.fixture
def own_redis():
    server = shutil.which("redis-server")
    assert server, "redis-server is not installed"
    port = free_port()

    def start() -> subprocess.Popen:
        p = subprocess.Popen([server, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"],
                             stdout=subprocess.DEVNULL)
        t0 = time.time()
        while time.time() - t0 < 10:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                return p
            except OSError:
                time.sleep(0.05)
        raise AssertionError("redis-server did not start")

    procs = [start()]
    yield port, procs, start
    for p in procs:
        p.kill()
        p.wait()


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
    assert r.status_code == 503 and "queue" in r.json()["detail"]
    r = client.post("/jobs", json={"type": "preop", "patient_id": "q-1"}, headers=h)
    assert r.status_code == 503 and "job queue unavailable" in r.json()["detail"]
    failed = client.get("/jobs", params={"state": "failed"}, headers=h).json()
    assert len(failed) == 1 and "could not reach the job queue" in failed[0]["error"]  # told, not lost
    assert client.get("/patients/q-1", headers=h).status_code == 200  # the rest of the API still answers
    procs.append(start())
    assert client.get("/health").json() == {"status": "ok"}
    assert client.post("/jobs", json={"type": "preop", "patient_id": "q-1"}, headers=h).status_code == 202
