"""Load test of the embedded service as a user starts it; prints one JSON object.

``gaitplan serve`` on loopback (SQLite, embedded Redis, one Celery worker solving for real) and
50 concurrent clients for 60 s, each: create a patient, submit a pre-operative job for it (after
the first solve, the cache answers them), poll the job about once a second until it is done,
read the patient list now and then, start over. Reports requests/s, median and p99 latency per
kind of request and overall, and the error rate (any answer but the expected 2xx is an error).
Usage: python benchmarks/load.py [--clients 50] [--seconds 60] [--port 8797] [--api-processes 2]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.api_latency import Conn, pct  # noqa: E402
from solver.problems.gait7 import thesis_patient  # noqa: E402

MODEL = thesis_patient().to_dict()


async def client(i: int, port: int, key: str, until: float, lat: dict[str, list[float]],
                 errors: dict[str, int]) -> None:
    c = Conn(port, key)
    await c.open()
    await asyncio.sleep(random.random())

    async def call(kind: str, method: str, path: str, body: bytes = b"", ok: int = 200) -> tuple[dict, bytes]:
        t = time.perf_counter()
        code, headers, data = await c.request(method, path, body)
        lat[kind].append(time.perf_counter() - t)
        if code != ok:
            errors[f"{kind} {code}"] += 1
        return headers, data

    n = 0
    while time.monotonic() < until:
        pid = f"load-{i}-{n}"
        n += 1
        await call("POST /patients", "POST", "/patients", json.dumps({"id": pid, "model": MODEL}).encode(), 201)
        headers, data = await call("POST /jobs", "POST", "/jobs",
                                   json.dumps({"type": "preop", "patient_id": pid}).encode(), 202)
        loc = headers.get("location")
        while loc and time.monotonic() < until:
            await asyncio.sleep(0.5 + random.random())
            _, data = await call("GET /jobs/{id}", "GET", loc)
            if json.loads(data or b"{}").get("state") in ("succeeded", "failed", "cancelled"):
                break
        if n % 3 == 0:
            await call("GET /patients", "GET", "/patients")
    c.w.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--port", type=int, default=8797)
    ap.add_argument("--api-processes", type=int, default=2, help="serve's --api-processes")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL")}
        env["GAITPLAN_MAX_ACTIVE_JOBS"] = "100000"  # the test measures the API, not the per-clinic limit
        srv = subprocess.Popen([sys.executable, "-m", "service.cli", "serve", "--data-dir", d, "--port", str(a.port),
                                "--api-processes", str(a.api_processes)],
                               env=env, stdout=subprocess.PIPE, text=True)
        try:
            key = ""
            while not key:
                line = srv.stdout.readline()
                if not line:
                    raise SystemExit("gaitplan serve exited")
                key = line.split()[-1] if line.startswith("API key:") else ""
            base = f"http://127.0.0.1:{a.port}"
            for _ in range(200):
                try:
                    if httpx.get(f"{base}/health", timeout=2).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                time.sleep(0.1)
            lat: dict[str, list[float]] = defaultdict(list)
            errors: dict[str, int] = defaultdict(int)
            t0 = time.perf_counter()

            async def all_clients() -> None:
                until = time.monotonic() + a.seconds
                await asyncio.gather(*(client(i, a.port, key, until, lat, errors) for i in range(a.clients)))

            asyncio.run(all_clients())
            wall = time.perf_counter() - t0
            jobs = httpx.get(f"{base}/jobs", params={"limit": 1000}, headers={"Authorization": f"Bearer {key}"}).json()
        finally:
            srv.send_signal(signal.SIGTERM)
            srv.wait(60)
    every = [v for xs in lat.values() for v in xs]
    ms = lambda v: round(1000 * v, 2)  # noqa: E731
    print(json.dumps({
        "cpu_count": os.cpu_count(), "api_processes": a.api_processes, "clients": a.clients,
        "seconds": round(wall, 1), "requests": len(every),
        "throughput_rps": round(len(every) / wall, 1), "median_ms": ms(statistics.median(every)),
        "p99_ms": ms(pct(every, 0.99)), "errors": sum(errors.values()),
        "error_rate": round(sum(errors.values()) / max(len(every), 1), 5), "error_kinds": dict(errors),
        "per_request": {k: {"n": len(v), "median_ms": ms(statistics.median(v)), "p99_ms": ms(pct(v, 0.99))}
                        for k, v in sorted(lat.items())},
        "jobs_submitted": len(lat["POST /jobs"]),
        "jobs_succeeded_in_window": sum(1 for j in jobs if j["state"] == "succeeded"),
    }))


if __name__ == "__main__":
    main()
