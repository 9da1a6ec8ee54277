"""Latency of POST /jobs and GET /jobs/{id} under 50 concurrent clients; prints one JSON object.

A real uvicorn server (one process) on a fresh SQLite file (or DATABASE_URL), jobs enqueued to
the machine's Redis (db 14, flushed; no worker consumes them: the solving happens elsewhere).
Usage: python benchmarks/api_latency.py [--clients 50] [--requests 20] [--interval S]
With --interval 0 the clients fire back to back (the server's saturation: latency is then
queueing, Little's law); --interval 1 is 50 clients polling about once a second.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import redis

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service.settings import Settings  # noqa: E402
from service.storage import create_key, migrate  # noqa: E402
from solver.problems.gait7 import thesis_patient  # noqa: E402

REDIS_URL = "redis://127.0.0.1:6379/14"


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


class Conn:
    """A minimal keep-alive HTTP/1.1 client: httpx's async client used more CPU than the server."""

    def __init__(self, port: int, key: str) -> None:
        self.port, self.auth = port, f"Authorization: Bearer {key}\r\n"

    async def open(self) -> None:
        self.r, self.w = await asyncio.open_connection("127.0.0.1", self.port)

    async def request(self, method: str, path: str, body: bytes = b"") -> tuple[int, dict[str, str], bytes]:
        head = (f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n{self.auth}"
                f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n")
        self.w.write(head.encode() + body)
        await self.w.drain()
        status_line = await self.r.readline()
        headers: dict[str, str] = {}
        while (line := await self.r.readline()) not in (b"\r\n", b""):
            k, v = line.decode().split(":", 1)
            headers[k.strip().lower()] = v.strip()
        data = await self.r.readexactly(int(headers.get("content-length", 0)))
        return int(status_line.split()[1]), headers, data


async def client_loop(port: int, key: str, n: int, post: list[float], get: list[float], interval: float) -> None:
    c = Conn(port, key)
    await c.open()
    if interval:
        await asyncio.sleep(interval * random.random())  # polling clients do not start in step
    body = json.dumps({"type": "preop", "patient_id": "bench"}).encode()
    for _ in range(n):
        t = time.perf_counter()
        code, headers, data = await c.request("POST", "/jobs", body)
        post.append(time.perf_counter() - t)
        assert code == 202, data
        t = time.perf_counter()
        code, _, data = await c.request("GET", headers["location"])
        get.append(time.perf_counter() - t)
        assert code == 200, data
        if interval:
            await asyncio.sleep(interval * (0.5 + random.random()))
    c.w.close()


async def run(port: int, key: str, clients: int, requests: int,
              interval: float) -> tuple[list[float], list[float], float]:
    post: list[float] = []
    get: list[float] = []
    c = Conn(port, key)
    await c.open()
    await c.request("POST", "/patients", json.dumps({"id": "bench", "model": thesis_patient().to_dict()}).encode())
    c.w.close()
    t = time.perf_counter()
    await asyncio.gather(*(client_loop(port, key, requests, post, get, interval) for _ in range(clients)))
    return post, get, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--requests", type=int, default=20, help="POST+GET pairs per client")
    ap.add_argument("--port", type=int, default=8799)
    ap.add_argument("--processes", type=int, default=1, help="uvicorn worker processes")
    ap.add_argument("--interval", type=float, default=0.0,
                    help="mean pause of each client between its POST+GET pairs (0: back to back)")
    a = ap.parse_args()
    redis.Redis.from_url(REDIS_URL).flushdb()
    with tempfile.TemporaryDirectory() as d:
        url = os.environ.get("DATABASE_URL") or f"sqlite:///{d}/bench.db"
        migrate(url)
        key = create_key(url, "bench")
        env = {**os.environ, "DATABASE_URL": url, "REDIS_URL": REDIS_URL, "GAITPLAN_MAX_ACTIVE_JOBS": "100000"}
        srv = subprocess.Popen([sys.executable, "-m", "uvicorn", "--factory", "service.app:create_app",
                                "--port", str(a.port), "--log-level", "warning", "--workers", str(a.processes)],
                               env=env)
        try:
            base = f"http://127.0.0.1:{a.port}"
            for _ in range(100):
                try:
                    if httpx.get(f"{base}/health").status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.1)
            post, get, wall = asyncio.run(run(a.port, key, a.clients, a.requests, a.interval))
        finally:
            srv.terminate()
            srv.wait()
    redis.Redis.from_url(REDIS_URL).flushdb()
    ms = lambda v: round(1000 * v, 2)  # noqa: E731
    print(json.dumps({
        "cpu_count": os.cpu_count(), "clients": a.clients, "interval_s": a.interval, "requests": len(post) + len(get),
        "database": url.split(":")[0], "api_processes": a.processes,
        "api_threads": Settings().api_threads, "wall_s": round(wall, 2),
        "throughput_rps": round((len(post) + len(get)) / wall, 1),
        "post_jobs_median_ms": ms(statistics.median(post)), "post_jobs_p99_ms": ms(pct(post, 0.99)),
        "get_job_median_ms": ms(statistics.median(get)), "get_job_p99_ms": ms(pct(get, 0.99)),
    }))


if __name__ == "__main__":
    main()
