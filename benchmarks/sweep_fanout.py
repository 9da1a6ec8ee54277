"""A sweep of φ(g(p)) over Ω_p (Fig. 7.13) in one part and in two parts; prints one JSON object.

A real Celery worker with two prefork processes (two "workers" on this 2-core machine) on the
machine's Redis (db 13, flushed) and a fresh SQLite file; the jobs go through the API. Each sweep
belongs to its own clinic, so neither finds the other's solutions in the cache. Both worker
processes load the compiled solvers first (two pre-operative jobs), so the times compare solving.
With --after-predict each clinic first runs a (untimed) prediction, so the sweep finds g(p_pre)
and g(p_nom) in the cache, as after the usual order of work; without it the sweep's time includes
that serial start (pre-operative solve, homotopy to p_nom), which no number of workers shortens.
A sweep's time is the job's own (created → finished, as the service records it); the client
polls once a second. Two figures say how much of two cores the machine gave: the hypervisor's steal share during each
sweep (/proc/stat) and the speed-up of a floating-point kernel in two processes over one.
Usage: python benchmarks/sweep_fanout.py [--points 5] [--box-deg 0:10,0:10] [--threads 2]
       [--after-predict] [--dump FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import redis
from fastapi.testclient import TestClient

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service.app import create_app  # noqa: E402
from service.settings import Settings  # noqa: E402
from service.storage import create_key, migrate  # noqa: E402
from solver.problems.gait7 import thesis_patient  # noqa: E402

REDIS_URL = "redis://127.0.0.1:6379/13"
FP_KERNEL = "import time, numpy as np\na = np.random.rand(200, 200)\nt = time.perf_counter()\n" \
            "for _ in range(1500): a @ a\nprint(time.perf_counter() - t)"


def cpu_times() -> list[int]:
    """The machine's CPU counters (/proc/stat): user nice system idle iowait irq softirq steal."""
    return [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:9]]


def steal_share(before: list[int], after: list[int]) -> float:
    """The share of CPU time the hypervisor gave to others meanwhile (0 on a machine of one's own)."""
    d = [b - a for a, b in zip(before, after, strict=True)]
    return round(d[7] / max(sum(d), 1), 3)


def two_process_ceiling() -> float:
    """What two single-threaded floating-point processes get out of this machine at once: 2 × (time
    alone) / (time side by side); 2.0 on two free cores, less where they share one (SMT, a busy host)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}

    def run(n: int) -> float:
        ps = [subprocess.Popen([sys.executable, "-c", FP_KERNEL], env=env, stdout=subprocess.PIPE, text=True)
              for _ in range(n)]
        return max(float(p.communicate()[0]) for p in ps)

    alone = min(run(1) for _ in range(2))
    together = min(run(2) for _ in range(2))
    return round(2 * alone / together, 2)


def finished(client: TestClient, job_id: str, headers: dict[str, str], timeout: float = 1800.0) -> dict[str, Any]:
    """Poll once a second, as ``gaitplan demo`` does (on two busy cores, the poller's CPU is the parts')."""
    t0 = time.time()
    while (job := client.get(f"/jobs/{job_id}", headers=headers).json())["state"] in ("queued", "running"):
        if time.time() - t0 > timeout:
            raise SystemExit(f"job {job_id} not done after {timeout} s: {job}")
        time.sleep(1.0)
    if job["state"] != "succeeded":
        raise SystemExit(f"job {job_id} {job['state']}: {job['error']}")
    return job


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=5, help="grid points per axis")
    ap.add_argument("--box-deg", default="0:10,0:10")
    ap.add_argument("--threads", type=int, default=2, help="threads per solve (GAITPLAN_SOLVER_THREADS)")
    ap.add_argument("--after-predict", action="store_true", help="g(p_pre) and g(p_nom) cached before the sweep")
    ap.add_argument("--dump", help="write both sweeps' results (JSON) to this file")
    a = ap.parse_args()
    box = [[float(v) for v in iv.split(":")] for iv in a.box_deg.split(",")]
    nominal = [(lo + hi) / 2 for lo, hi in box]
    redis.Redis.from_url(REDIS_URL).flushdb()
    with tempfile.TemporaryDirectory() as d:
        url = f"sqlite:///{d}/bench.db"
        migrate(url)
        env = {**os.environ, "DATABASE_URL": url, "REDIS_URL": REDIS_URL, "GAITPLAN_SOLVER_THREADS": str(a.threads)}
        worker = subprocess.Popen(
            [sys.executable, "-m", "celery", "-A", "worker.celery_app", "worker", "--pool=prefork",
             "--concurrency=2", "-Q", "gaitplan", "--loglevel=WARNING", "-n", f"bench-{os.getpid()}@%h"], env=env)
        try:
            app = create_app(Settings(DATABASE_URL=url, REDIS_URL=REDIS_URL, reaper_interval_s=0))
            model = thesis_patient().to_dict()
            out: dict[str, Any] = {"cpu_count": os.cpu_count(), "worker_processes": 2, "threads_per_solve": a.threads,
                                   "points": a.points ** 2,
                                   "box_deg": box, "after_predict": a.after_predict}
            with TestClient(app) as client:
                warm = {"Authorization": f"Bearer {create_key(url, 'warm-up')}"}
                client.post("/patients", json={"id": "w", "model": model}, headers=warm)
                ids = [client.post("/jobs", json={"type": "preop", "patient_id": "w"}, headers=warm).json()["id"]
                       for _ in range(2)]
                for jid in ids:
                    finished(client, jid, warm)
                results = {}
                for parts in (1, 2):
                    h = {"Authorization": f"Bearer {create_key(url, f'clinic-{parts}')}"}
                    client.post("/patients", json={"id": "p", "model": model}, headers=h)
                    iv = client.post("/patients/p/interventions", headers=h, json={
                        "p_nominal_deg": nominal, "box_deg": box, "assessment": "objective"}).json()["id"]
                    if a.after_predict:
                        finished(client, client.post("/jobs", headers=h, json={
                            "type": "predict", "patient_id": "p", "intervention_id": iv}).json()["id"], h)
                    t, cpu = time.perf_counter(), cpu_times()
                    jid = client.post("/jobs", headers=h, json={
                        "type": "sweep", "patient_id": "p", "intervention_id": iv,
                        "options": {"points_per_axis": a.points, "parts": parts}}).json()["id"]
                    job = finished(client, jid, h)
                    out[f"parts_{parts}_s"] = round(job["timings"]["total_s"], 2)  # the service's own clock
                    out[f"parts_{parts}_polled_s"] = round(time.perf_counter() - t, 2)
                    out[f"parts_{parts}_cpu_steal"] = steal_share(cpu, cpu_times())
                    results[parts] = client.get(f"/jobs/{jid}/result", headers=h).json()
            out["speedup"] = round(out["parts_1_s"] / out["parts_2_s"], 2)
            out["machine_two_process_ceiling"] = two_process_ceiling()
            one, two = ([q["value"] for q in results[k]["points"]] for k in (1, 2))
            out["max_relative_difference"] = max(abs(x - y) / abs(x) for x, y in zip(one, two, strict=True))
            out["worst_p_deg"] = {k: results[k]["worst"]["p"] for k in (1, 2)}
            out["parts_points"] = results[2].get("parts_points")
            out["parts_wall_s"] = [round(w, 2) for w in results[2].get("parts_wall_s") or [] if w is not None]
            for k in (1, 2):
                pts = results[k]["points"]
                out[f"parts_{k}_iterations"] = sum(q["iterations"] for q in pts)
                out[f"parts_{k}_point_s"] = round(sum(q["wall_s"] for q in pts), 2)
                out[f"parts_{k}_routes"] = {r: sum(q["route"] == r for q in pts) for r in {q["route"] for q in pts}}
        finally:
            worker.terminate()
            worker.wait(60)
    redis.Redis.from_url(REDIS_URL).flushdb()
    if a.dump:
        Path(a.dump).write_text(json.dumps(results))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
