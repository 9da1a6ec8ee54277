"""``gaitplan serve`` as a user runs it: it prints the docs URL and a key, answers, supervises its
worker and its Redis (each killed with SIGKILL is restarted and a job then runs), and SIGTERM
stops everything it started."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time

import httpx
import pytest

from .service_helpers import thesis_model

pytestmark = pytest.mark.slow


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def _tree(pid: int) -> set[int]:
    seen, todo = set(), [pid]
    while todo:
        p = todo.pop()
        for c in _children(p):
            if c not in seen:
                seen.add(c)
                todo.append(c)
    return seen


def _until(what, timeout=60.0, every=0.3):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = what()
        if v:
            return v
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s")


def _healthy(url: str) -> bool:
    try:
        return httpx.get(f"{url}/health", timeout=3).status_code == 200
    except httpx.HTTPError:
        return False


def test_serve_supervises_and_stops_everything(tmp_path):
    port = _port()
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL")}
    serve = subprocess.Popen([sys.executable, "-m", "service.cli", "serve", "--data-dir", str(tmp_path),
                              "--port", str(port)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    lines: list[str] = []
    try:
        while not any(line.startswith("API key:") for line in lines):
            line = serve.stdout.readline()
            assert line, "".join(lines)
            lines.append(line)
        assert f"Docs: http://127.0.0.1:{port}/docs\n" in lines
        key = next(line for line in lines if line.startswith("API key:")).split()[-1]
        url, auth = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {key}"}
        _until(lambda: _healthy(url))
        # The worker, killed as a whole, comes back.
        celery = [p for p in _children(serve.pid) if b"celery" in open(f"/proc/{p}/cmdline", "rb").read()]
        assert len(celery) == 1
        os.kill(celery[0], signal.SIGKILL)
        _until(lambda: [p for p in _children(serve.pid) if p != celery[0]
                        and b"celery" in open(f"/proc/{p}/cmdline", "rb").read()])
        # So does the embedded Redis.
        info = subprocess.run(["redis-cli", "-s", str(tmp_path / "redis.sock"), "info", "server"],
                              capture_output=True, text=True).stdout
        redis_pid = int(re.search(r"process_id:(\d+)", info).group(1))
        os.kill(redis_pid, signal.SIGKILL)
        _until(lambda: not _healthy(url) or redis_pid not in _tree(1), timeout=10)
        _until(lambda: _healthy(url), timeout=60)
        # And a job runs through both.
        r = httpx.post(f"{url}/patients", json={"id": "s-1", "model": thesis_model()}, headers=auth)
        assert r.status_code == 201
        jid = httpx.post(f"{url}/jobs", json={"type": "preop", "patient_id": "s-1"}, headers=auth).json()["id"]
        job = _until(lambda: (j := httpx.get(f"{url}/jobs/{jid}", headers=auth).json())["state"]
                     in ("succeeded", "failed") and j, timeout=600, every=1.0)
        assert job["state"] == "succeeded", job
        started = _tree(serve.pid)
    finally:
        serve.send_signal(signal.SIGTERM)
        serve.wait(60)
    time.sleep(1.0)
    alive = [p for p in started if os.path.exists(f"/proc/{p}") and b"zombie" not in
             open(f"/proc/{p}/status", "rb").read().lower()]
    assert serve.returncode == 0 and not alive, alive
    ping = subprocess.run(["redis-cli", "-s", str(tmp_path / "redis.sock"), "ping"], capture_output=True, text=True)
    assert "PONG" not in ping.stdout  # the embedded Redis is gone too
