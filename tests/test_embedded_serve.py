"""``gaitplan serve`` as a user runs it: it prints the docs URL and a key, answers, supervises its
worker, its API processes and its Redis (each killed with SIGKILL is restarted and a job then
runs), and SIGTERM stops everything it started."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import httpx
import pytest

from .service_helpers import free_port, thesis_model

pytestmark = [pytest.mark.slow, pytest.mark.processes]


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def _cmdline(pid: int) -> bytes:
    """A process's command line; empty once it has gone (pgrep may list one that serve reaps next)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read()
    except OSError:
        return b""


def _api_processes(pid: int) -> list[int]:
    return [p for p in _children(pid) if b"service.api_process" in _cmdline(p)]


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


def _serve(data_dir, port: int, **settings: str) -> tuple[subprocess.Popen, str, list[str]]:
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL")} | settings
    serve = subprocess.Popen([sys.executable, "-m", "service.cli", "serve", "--data-dir", str(data_dir),
                              "--port", str(port)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    lines: list[str] = []
    while not any(line.startswith("API key:") for line in lines):
        line = serve.stdout.readline()
        assert line, "".join(lines)
        lines.append(line)
    _until(lambda: _healthy(f"http://127.0.0.1:{port}"))
    return serve, next(line for line in lines if line.startswith("API key:")).split()[-1], lines


def _live(pids) -> list[int]:
    def alive(p: int) -> bool:
        try:
            with open(f"/proc/{p}/status", "rb") as f:
                return b"zombie" not in f.read().lower()
        except OSError:
            return False

    return [p for p in pids if alive(p)]


def _our_redis(data_dir) -> list[int]:
    """redis-server processes (daemons, outside serve's process tree) serving this data dir."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        title = _cmdline(int(d))  # redis-server retitles itself with its socket
        if b"redis-server" in title and str(data_dir).encode() in title:
            out.append(int(d))
    return out


def test_serve_supervises_and_stops_everything(tmp_path):
    port = free_port()
    serve, key, lines = _serve(tmp_path, port)
    try:
        assert f"Docs: http://127.0.0.1:{port}/docs\n" in lines
        url, auth = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {key}"}
        # The worker, killed as a whole, comes back.
        celery = [p for p in _children(serve.pid) if b"celery" in _cmdline(p)]
        assert len(celery) == 1
        os.kill(celery[0], signal.SIGKILL)
        _until(lambda: [p for p in _children(serve.pid) if p != celery[0]
                        and b"celery" in _cmdline(p)])
        # So does an API process (it takes over its predecessor's socket).
        api = _api_processes(serve.pid)
        assert len(api) == 2, api
        os.kill(api[0], signal.SIGKILL)
        _until(lambda: len(new := _api_processes(serve.pid)) == 2 and api[0] not in new, timeout=30)
        _until(lambda: _healthy(url), timeout=30)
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
        # A report link signed by one API process opens on any: fresh connections land on both.
        link = httpx.post(f"{url}/jobs/{jid}/report-link", headers=auth).json()["url"]
        assert [httpx.get(f"{url}{link}").status_code for _ in range(12)] == [200] * 12
        # A backup is taken while it runs; a restore, or a second serve, waits until it has stopped.
        env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL")}
        cli = [sys.executable, "-m", "service.cli"]
        backup = tmp_path.parent / f"{tmp_path.name}-backup.db"
        assert subprocess.run([*cli, "backup", str(backup), "--data-dir", str(tmp_path)], env=env).returncode == 0
        refused = subprocess.run([*cli, "restore", str(backup), "--data-dir", str(tmp_path)], env=env,
                                 capture_output=True, text=True, timeout=60)
        assert refused.returncode == 1 and "held by a running `gaitplan serve`" in refused.stderr, refused
        # Every process serve started holds the lock too: one that outlives a killed serve still does.
        lock = str(tmp_path / "gaitplan.db.lock")
        for child in [*_api_processes(serve.pid), *(p for p in _children(serve.pid) if b"celery" in _cmdline(p))]:
            assert lock in [os.path.realpath(f"/proc/{child}/fd/{fd}") for fd in os.listdir(f"/proc/{child}/fd")]
        started = _tree(serve.pid)
    finally:
        serve.send_signal(signal.SIGTERM)
        serve.wait(60)
    time.sleep(1.0)
    alive = _live(started)
    assert serve.returncode == 0 and not alive, alive
    opened = {f.name: oct(f.stat().st_mode & 0o777) for f in tmp_path.iterdir() if f.stat().st_mode & 0o077}
    assert not opened, opened  # the database, Redis's dump written as it stopped: the service user's only
    restored = subprocess.run([*cli, "restore", str(backup), "--data-dir", str(tmp_path)], env=env,
                              capture_output=True, text=True, timeout=120)
    assert restored.returncode == 0 and "restored" in restored.stdout, restored
    ping = subprocess.run(["redis-cli", "-s", str(tmp_path / "redis.sock"), "ping"], capture_output=True, text=True)
    assert "PONG" not in ping.stdout and not _our_redis(tmp_path)  # the embedded Redis is gone too


def test_a_killed_serve_comes_back_and_its_jobs_continue(tmp_path):
    """SIGKILL to serve itself: its worker follows it (PDEATHSIG), its Redis is stopped by the next
    serve, which queues the unfinished job again; the job then finishes."""
    serve, key, _ = _serve(tmp_path, port := free_port())
    url, auth = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {key}"}
    assert httpx.post(f"{url}/patients", json={"id": "k-1", "model": thesis_model()}, headers=auth).status_code == 201
    jid = httpx.post(f"{url}/jobs", json={"type": "preop", "patient_id": "k-1"}, headers=auth).json()["id"]
    first = _tree(serve.pid)
    serve.kill()
    serve.wait()
    _until(lambda: not _live(first), timeout=300)  # the worker ends with its parent (after its task, if any)
    assert len(_our_redis(tmp_path)) == 1  # the killed serve's Redis outlived it
    again, key2, _ = _serve(tmp_path, port)  # the same port: nothing of the killed serve holds it
    try:
        assert len(_our_redis(tmp_path)) == 1  # the new serve stopped it and runs its own
        assert key2 == key  # the data dir keeps its key
        job = _until(lambda: (j := httpx.get(f"{url}/jobs/{jid}", headers=auth).json())["state"]
                     in ("succeeded", "failed") and j, timeout=600, every=1.0)
        assert job["state"] == "succeeded", job
        second = _tree(again.pid)
    finally:
        again.send_signal(signal.SIGTERM)
        again.wait(60)
    time.sleep(1.0)
    assert not _live(first | second) and not _our_redis(tmp_path)


def test_a_cancel_during_one_long_solve_ends_the_job_and_its_child_not_the_worker(tmp_path):
    """A classical job cancelled inside its one NLP (6.7), which has no step to stop at: past the grace
    it is cancelled, its patient can be erased at once, and the worker's new child runs the next job."""
    # a lease of 8 s: the watch looks every 2 s, well inside the classical NLP's ~20 s on this machine
    serve, key, _ = _serve(tmp_path, port := free_port(), GAITPLAN_CANCEL_GRACE_S="2", GAITPLAN_LEASE_S="8")
    url, auth = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {key}"}
    try:
        assert httpx.post(f"{url}/patients", json={"id": "c-1", "model": thesis_model()},
                          headers=auth).status_code == 201
        iv = httpx.post(f"{url}/patients/c-1/interventions", headers=auth, json={
            "p_nominal_deg": [5.0, 5.0], "box_deg": [[0.0, 10.0], [0.0, 10.0]]}).json()["id"]
        jid = httpx.post(f"{url}/jobs", json={"type": "classical", "patient_id": "c-1", "intervention_id": iv},
                         headers=auth).json()["id"]
        _until(lambda: (httpx.get(f"{url}/jobs/{jid}", headers=auth).json().get("progress") or {}).get("stage")
               == "classical", timeout=300, every=0.5)
        asked = time.time()
        assert httpx.delete(f"{url}/jobs/{jid}", headers=auth).status_code == 202
        job = _until(lambda: (j := httpx.get(f"{url}/jobs/{jid}", headers=auth).json())["state"] != "running" and j,
                     timeout=60, every=0.5)
        assert job["state"] == "cancelled" and "its solve was stopped" in job["progress"]["message"], job
        assert time.time() - asked < 2 + 2 + 5  # the grace, the watch's poll, this loop
        assert httpx.delete(f"{url}/patients/c-1", headers=auth).status_code == 204
        assert httpx.post(f"{url}/patients", json={"id": "c-2", "model": thesis_model()},
                          headers=auth).status_code == 201
        nxt = httpx.post(f"{url}/jobs", json={"type": "preop", "patient_id": "c-2"}, headers=auth).json()["id"]
        done = _until(lambda: (j := httpx.get(f"{url}/jobs/{nxt}", headers=auth).json())["state"]
                      in ("succeeded", "failed") and j, timeout=300, every=1.0)
        assert done["state"] == "succeeded", done
    finally:
        serve.send_signal(signal.SIGTERM)
        serve.wait(60)
