"""Latency of POST /jobs and GET /jobs/{id} under 50 concurrent clients; prints one JSON object.

A real uvicorn server (one process) on a fresh SQLite file (or DATABASE_URL), jobs enqueued to
the machine's Redis (db 14, flushed; no worker consumes them: the solving happens elsewhere).
Usage: python benchmarks/api_latency.py [--clients 50] [--requests 20]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import redis

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service.storage import create_key, migrate  # noqa: E402
from solver.problems.gait7 import thesis_patient  # noqa: E402

REDIS_URL = "redis://127.0.0.1:6379/14"


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


async def client_loop(c: httpx.AsyncClient, n: int, post: list[float], get: list[float]) -> None:
    for _ in range(n):
        t = time.perf_counter()
        r = await c.post("/jobs", json={"type": "preop", "patient_id": "bench"})
        post.append(time.perf_counter() - t)
        assert r.status_code == 202, r.text
        t = time.perf_counter()
        r = await c.get(r.headers["location"])
        get.append(time.perf_counter() - t)
        assert r.status_code == 200


async def run(base: str, key: str, clients: int, requests: int) -> tuple[list[float], list[float], float]:
    post: list[float] = []
    get: list[float] = []
    limits = httpx.Limits(max_connections=clients)
    async with httpx.AsyncClient(base_url=base, headers={"Authorization": f"Bearer {key}"}, limits=limits,
                                 timeout=60) as c:
        await c.post("/patients", json={"id": "bench", "model": thesis_patient().to_dict()})
        t = time.perf_counter()
        await asyncio.gather(*(client_loop(c, requests, post, get) for _ in range(clients)))
        return post, get, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--requests", type=int, default=20, help="POST+GET pairs per client")
    ap.add_argument("--port", type=int, default=8799)
    a = ap.parse_args()
    redis.Redis.from_url(REDIS_URL).flushdb()
    with tempfile.TemporaryDirectory() as d:
        url = os.environ.get("DATABASE_URL") or f"sqlite:///{d}/bench.db"
        migrate(url)
        key = create_key(url, "bench")
        env = {**os.environ, "DATABASE_URL": url, "REDIS_URL": REDIS_URL}
        srv = subprocess.Popen([sys.executable, "-m", "uvicorn", "--factory", "service.app:create_app",
                                "--port", str(a.port), "--log-level", "warning"], env=env)
        try:
            base = f"http://127.0.0.1:{a.port}"
            for _ in range(100):
                try:
                    if httpx.get(f"{base}/health").status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.1)
            post, get, wall = asyncio.run(run(base, key, a.clients, a.requests))
        finally:
            srv.terminate()
            srv.wait()
    redis.Redis.from_url(REDIS_URL).flushdb()
    ms = lambda v: round(1000 * v, 2)  # noqa: E731
    print(json.dumps({
        "cpu_count": os.cpu_count(), "clients": a.clients, "requests": len(post) + len(get),
        "database": url.split(":")[0], "wall_s": round(wall, 2),
        "throughput_rps": round((len(post) + len(get)) / wall, 1),
        "post_jobs_median_ms": ms(statistics.median(post)), "post_jobs_p99_ms": ms(pct(post, 0.99)),
        "get_job_median_ms": ms(statistics.median(get)), "get_job_p99_ms": ms(pct(get, 0.99)),
    }))


if __name__ == "__main__":
    main()
