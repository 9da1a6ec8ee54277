"""``gaitplan demo``: a client (httpx) that runs the thesis's analysis on a running service.

Registers the Section 7.2 patient, plans p_nom = 5° on both knees with Ω_p = [0°, 10°]²,
submits the worst case, shows progress while polling, and prints the verdict.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import httpx

from solver.problems.gait7 import OMEGA_DEG, P_NOM_DEG, thesis_patient

PATIENT_ID = "demo-thesis-7-2"


def _key(args: argparse.Namespace) -> str:
    if args.key:
        return args.key
    if os.environ.get("GAITPLAN_API_KEY"):
        return os.environ["GAITPLAN_API_KEY"]
    from .settings import get_settings

    path = (Path(args.data_dir) if args.data_dir else get_settings().data_dir) / "api_key"
    if path.exists():
        return path.read_text().strip()
    raise SystemExit("gaitplan demo: no API key (--key, GAITPLAN_API_KEY, or the data dir of `gaitplan serve`)")


def _check(r: httpx.Response) -> dict[str, Any]:
    if r.status_code >= 400:
        raise SystemExit(f"gaitplan demo: {r.request.method} {r.request.url.path} → {r.status_code}: {r.text[:500]}")
    return r.json() if r.content else {}


def run_demo(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    say = (lambda *_: None) if args.json else (lambda *a: print(*a, file=sys.stderr, flush=True))
    with httpx.Client(base_url=args.url, headers={"Authorization": f"Bearer {_key(args)}"}, timeout=30) as c:
        model = thesis_patient().to_dict()
        r = c.put(f"/patients/{PATIENT_ID}", json={"model": model})
        if r.status_code == 404:
            r = c.post("/patients", json={"id": PATIENT_ID, "model": model})
        _check(r)
        say(f"patient {PATIENT_ID}: the crouch-gait walker of Section 7.2, p_pre = 20°/20°")
        iv = _check(c.post(f"/patients/{PATIENT_ID}/interventions", json={
            "p_nominal_deg": list(P_NOM_DEG), "box_deg": [list(b) for b in OMEGA_DEG], "assessment": "objective"}))
        say(f"intervention: p_nom = {P_NOM_DEG}°, Ω_p = {OMEGA_DEG}°")
        job = _check(c.post("/jobs", json={"type": "worst_case", "patient_id": PATIENT_ID,
                                           "intervention_id": iv["id"]}))
        if args.no_wait:
            print(json.dumps({"job_id": job["id"]}))
            return 0
        say(f"job {job['id']} accepted; polling")
        last = ""
        while job["state"] in ("queued", "running"):
            if time.perf_counter() - t0 > args.timeout:
                raise SystemExit(f"gaitplan demo: job {job['id']} still {job['state']} after {args.timeout:.0f} s")
            time.sleep(1.0)
            job = _check(c.get(f"/jobs/{job['id']}"))
            msg = job["progress"].get("message", "")
            if msg != last:
                say(f"  [{job['state']}] {msg}")
                last = msg
        result = _check(c.get(f"/jobs/{job['id']}/result")) if job["state"] == "succeeded" else {}
    out = {
        "job_id": job["id"], "state": job["state"], "error": job["error"],
        "verdict": result.get("verdict"), "p_worst_deg": result.get("p_worst_deg"),
        "phi_worst": result.get("phi_worst"), "phi_preop": result.get("phi_preop"),
        "phi_nominal": result.get("phi_nominal"), "lower_level_solves": result.get("lower_level_solves"),
        "cache_hits": result.get("cache_hits"), "wall_s": round(time.perf_counter() - t0, 2),
    }
    if args.json:
        print(json.dumps(out))
    elif job["state"] == "succeeded":
        margin = result["phi_preop"] - result["phi_worst"]
        print(f"{result['verdict'].capitalize()}: the worst outcome within Ω_p (p = {result['p_worst_deg']}°, "
              f"φ = {result['phi_worst']:.4f}) against today's gait (φ = {result['phi_preop']:.4f}), margin "
              f"{margin:+.4f}; planned outcome φ = {result['phi_nominal']:.4f}. {out['cache_hits']} cache hits, "
              f"{out['wall_s']:.1f} s.")
    else:
        print(f"job {job['id']} {job['state']}: {job['error']}")
    return 0 if job["state"] == "succeeded" else 1
