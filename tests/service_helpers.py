"""Shared by the service tests: databases (a fresh SQLite file, the machine's Postgres, database
`test`), a served app, a TCP relay that can be cut, Celery workers and polling a job."""

from __future__ import annotations

import contextlib
import copy
import math
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

from sqlalchemy import create_engine, text

from service.models import Base
from solver.problems.gait7 import thesis_patient

XDIST_WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw") or 0)
"""This test process's index under pytest-xdist (0 without it): each process has its own Postgres
database and Redis database, so tests in parallel processes never see each other's rows or queues."""
_POSTGRES_BASE = os.environ.get("GAITPLAN_TEST_POSTGRES", "postgresql+psycopg://postgres@127.0.0.1:5432/test")
POSTGRES_URL = _POSTGRES_BASE if XDIST_WORKER == 0 else f"{_POSTGRES_BASE}_gw{XDIST_WORKER}"
REDIS_URL = os.environ.get("GAITPLAN_TEST_REDIS", f"redis://127.0.0.1:6379/{15 - XDIST_WORKER % 16}")


def _create_database(url: str) -> None:
    """``url``'s database, created from the base database if it does not exist yet."""
    name = url.rsplit("/", 1)[1]
    eng = create_engine(_POSTGRES_BASE, isolation_level="AUTOCOMMIT")
    with eng.connect() as c:
        if c.scalar(text("SELECT 1 FROM pg_database WHERE datname = :n"), {"n": name}) is None:
            c.execute(text(f'CREATE DATABASE "{name}"'))
    eng.dispose()


def reset_postgres(url: str = POSTGRES_URL) -> None:
    """Drop every table of ours (and Alembic's) so the migrations run on an empty database."""
    if url != _POSTGRES_BASE:
        _create_database(url)
    eng = create_engine(url)
    with eng.begin() as c:
        Base.metadata.drop_all(c)
        c.execute(text("DROP TABLE IF EXISTS alembic_version"))
    eng.dispose()


def free_port() -> int:
    """A TCP port on 127.0.0.1 nobody listens on right now."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextlib.contextmanager
def served(app: Any) -> Iterator[str]:
    """``app`` served by uvicorn on a free loopback port, in a thread; its base URL."""
    import threading
    import time

    import uvicorn

    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(10)


def fresh_database(kind: str, tmp_path_factory: Any) -> str:
    """A migrated, empty database: a new SQLite file, or the machine's Postgres reset."""
    from service.storage import migrate

    if kind == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'gaitplan.db'}"
    else:
        url = POSTGRES_URL
        reset_postgres(url)
    migrate(url)
    return url


def thesis_model() -> dict[str, Any]:
    return copy.deepcopy(thesis_patient().to_dict())


def intervention(p=(5.0, 5.0), box=((0.0, 10.0), (0.0, 10.0)), assessment="objective") -> dict[str, Any]:
    return {"p_nominal_deg": list(p), "box_deg": [list(b) for b in box], "assessment": assessment}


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


def start_worker(env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "celery", "-A", "worker.celery_app", "worker", "--pool=prefork", "--concurrency=1",
         "-Q", "gaitplan", "--loglevel=WARNING", "-n", f"test-{os.getpid()}-{time.time_ns()}@%h"],
        env=env,
    )


def stop_worker(w: subprocess.Popen) -> None:
    w.terminate()
    try:
        w.wait(30)
    except subprocess.TimeoutExpired:
        w.kill()
        w.wait()


def wait(client, job_id, timeout=900.0, until=("succeeded", "failed", "cancelled")):
    t0 = time.time()
    seen = []
    while time.time() - t0 < timeout:
        j = client.get(f"/jobs/{job_id}").json()
        seen.append(j["progress"].get("message"))
        if j["state"] in until:
            return j, seen
        time.sleep(0.3)
    raise AssertionError(f"job {job_id} still {j['state']} after {timeout} s: {j}")


def rad(*deg: float) -> tuple[float, ...]:
    """Degrees → radians, the solver's unit for angles."""
    return tuple(math.radians(d) for d in deg)
