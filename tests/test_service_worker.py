"""The service end to end: FastAPI + a real Celery worker (prefork) on the machine's Redis + SQLite.

Real IPOPT solves in the worker; polling until the job is done; the cache on a repeated
analysis; a solve that fails; cancellation of a running job; a worker process killed mid-job.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest
import redis
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from service.app import create_app
from service.lifecycle import owner_pid
from service.models import GridPoint, JobPart
from service.reaper import Reaper
from service.settings import Settings
from service.storage import create_key, migrate, session_scope

from .service_helpers import REDIS_URL, intervention, start_worker, stop_worker, thesis_model, wait

pytestmark = [pytest.mark.slow, pytest.mark.redis, pytest.mark.processes]
LEASE_S = 4.0
"""Short leases, so that a lost worker's job is requeued within seconds (the default is a minute)."""


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    redis.Redis.from_url(REDIS_URL).flushdb()
    url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'gaitplan.db'}"
    migrate(url)
    env = {**os.environ, "DATABASE_URL": url, "REDIS_URL": REDIS_URL, "GAITPLAN_PROGRESS_INTERVAL_S": "0.2",
           "GAITPLAN_LEASE_S": str(LEASE_S)}
    workers = {"w": start_worker(env)}
    app = create_app(Settings(DATABASE_URL=url, REDIS_URL=REDIS_URL, reaper_interval_s=1.0, lease_s=LEASE_S))
    key = create_key(url, "clinic-a")
    with TestClient(app) as client:
        client.headers["Authorization"] = f"Bearer {key}"
        yield client, workers, env
    stop_worker(workers["w"])


def setup_patient(client, pid, model=None, iv=None):
    assert client.post("/patients", json={"id": pid, "model": model or thesis_model()}).status_code == 201
    if iv is None:
        return None
    r = client.post(f"/patients/{pid}/interventions", json=iv)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_preop_job_runs_on_the_worker(live):
    client, _, _ = live
    setup_patient(client, "w-preop")
    r = client.post("/jobs", json={"type": "preop", "patient_id": "w-preop"})
    assert r.status_code == 202
    job, seen = wait(client, r.json()["id"])
    assert job["state"] == "succeeded", job
    assert any(m and "pre-operative" in m for m in seen)
    res = client.get(f"/jobs/{job['id']}/result").json()
    assert res["status"] == "success" and res["objective"] == pytest.approx(0.5132, rel=0.01)
    assert res["checks"]["all_passed"]
    sols = client.get(f"/jobs/{job['id']}/solutions").json()
    pre = [s for s in sols if s["role"] == "preop"]
    assert len(pre) == 1 and {s["id"] for s in sols} == {pre[0]["id"]}
    full = client.get(pre[0]["links"]["json"]).json()
    assert full["status"] == "success" and len(full["phases"]) == 2
    csv = client.get(pre[0]["links"]["csv"])
    assert csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.strip().splitlines()
    assert lines[0].startswith("time_s,phase,stance,x_p") and len(lines) == 1 + 22


def test_a_new_patient_starts_from_the_clinics_most_similar_patient(live):
    """After ``w-preop`` (the thesis patient), a smaller, asymmetric patient's g(p_pre) is
    reached by homotopy in θ from it, says so, compiles nothing and passes every check."""
    from solver.problems.gait7 import thesis_patient

    client, _, _ = live
    small = thesis_patient().scaled(mass=0.9, length=0.95).with_values({"knee_right_lower": np.radians(15.0)})
    setup_patient(client, "w-similar", model=small.to_dict())
    job, _ = wait(client, client.post("/jobs", json={"type": "preop", "patient_id": "w-similar"}).json()["id"])
    assert job["state"] == "succeeded", job
    res = client.get(f"/jobs/{job['id']}/result").json()
    assert res["preop_start"].startswith("patient homotopy"), res["preop_start"]
    assert res["checks"]["all_passed"] and res["p_deg"] == pytest.approx([20.0, 15.0])


def test_an_exam_built_child_calibrates_predicts_and_runs_a_worst_case(live):
    """The clinic's path through the API: a 9-year-old from the exam (15°/5°); its measured gait
    (here: the .mot the API exports of its predicted gait at 25°/8°) uploaded; a calibrate job
    on the worker finds 25°/8°; saved as version 2; then the pre-operative gait comes from the
    calibration's solution, a prediction and a worst case run on the calibrated child."""
    client, _, _ = live
    exam = {"age_years": 9, "body_mass_kg": 28.5, "height_m": 1.32, "gmfcs": "II",
            "topography": "unilateral_left", "knee_flexion_contracture_deg": {"left": 15, "right": 5}}
    assert client.post("/patients", json={"id": "w-child", "exam": exam}).status_code == 201
    iv = client.post("/patients/w-child/interventions", json={"p_nominal_deg": [25.0, 8.0],
                                                            "box_deg": [[24.0, 26.0], [7.0, 9.0]]}).json()["id"]
    job, _ = wait(client, client.post("/jobs", json={"type": "predict", "patient_id": "w-child",
                                                     "intervention_id": iv}).json()["id"])
    assert job["state"] == "succeeded", job
    nominal = next(s for s in client.get(f"/jobs/{job['id']}/solutions").json() if s["role"] == "nominal")
    mot = client.get(nominal["links"]["mot"]).content
    r = client.post("/patients/w-child/gaits", files={"file": ("child-walk.mot", mot, "text/plain")})
    assert r.status_code == 201, r.text
    gid = r.json()["id"]
    r = client.post("/jobs", json={"type": "calibrate", "patient_id": "w-child", "gait_id": gid})
    cal, seen = wait(client, r.json()["id"])
    assert cal["state"] == "succeeded", cal
    assert any(m and "BOBYQA evaluation" in m for m in seen)  # progress while it runs
    res = client.get(f"/jobs/{cal['id']}/result").json()
    assert res["fitted"] == {"knee_left_lower": pytest.approx(25.0, abs=0.5),
                             "knee_right_lower": pytest.approx(8.0, abs=0.5)}
    assert max(res["rms_deg"].values()) < 0.5 and not res["poor_fit"]
    page = client.get(f"/jobs/{cal['id']}/report").text
    assert "Calibrated:" in page and "Measured gait against the model" in page and "GMFCS level" in page
    saved = client.post("/patients/w-child/versions", json={"calibration_job_id": cal["id"]})
    assert saved.status_code == 201 and saved.json()["version"] == 2
    assert saved.json()["p_preop_deg"] == pytest.approx([res["fitted"]["knee_left_lower"],
                                                         res["fitted"]["knee_right_lower"]], abs=1e-6)
    pre, _ = wait(client, client.post("/jobs", json={"type": "preop", "patient_id": "w-child"}).json()["id"])
    assert pre["state"] == "succeeded" and client.get(f"/jobs/{pre['id']}/result").json()["cache_hits"] >= 1
    plan = client.post("/patients/w-child/interventions", json={"p_nominal_deg": [5.0, 5.0],
                                                              "box_deg": [[0.0, 10.0], [0.0, 10.0]]}).json()["id"]
    for kind in ("predict", "worst_case"):
        j, _ = wait(client, client.post("/jobs", json={"type": kind, "patient_id": "w-child",
                                                       "intervention_id": plan}).json()["id"])
        assert j["state"] == "succeeded", j
        out = client.get(f"/jobs/{j['id']}/result").json()
        assert out["status"] == "success"
    assert out["verdict"] in ("recommended", "not recommended") and out["p_worst_deg"] is not None
    # The worst case's report: the child from the exam on top, and the measured gait the model was
    # calibrated to drawn beside the model's curves, with the fit's RMS.
    page = client.get(f"/jobs/{j['id']}/report").text
    top = re.search(r'<p class="context" id="context">(.*?)</p>', page, re.S).group(1)
    assert all(w in top for w in ("9 years", "28.5 kg", "1.32 m", "GMFCS II", "unilateral left", "→ 5° planned")), top
    assert f"calibration job\n{cal['id']}" in page or f"calibration job {cal['id']}" in page
    kin = re.search(r'<section id="kinematics">.*?</section>', page, re.S).group(0)
    assert kin.count('data-label="measured"') == 4  # hip and knee, each side
    assert 'id="how-sure"' in page and "the answer came from a search guided by how the gait changes" in page


def test_a_switched_gait_job_runs_on_the_worker_with_progress(live):
    client, _, _ = live
    setup_patient(client, "w-switched")
    r = client.post("/jobs", json={"type": "switched_gait", "patient_id": "w-switched",
                                   "options": {"homotopy_iterations": 3}})
    assert r.status_code == 202, r.text
    job, seen = wait(client, r.json()["id"])
    assert job["state"] == "succeeded", job
    assert any(m and m.startswith("γ = ") for m in seen)  # the homotopy's steps, as they happen
    res = client.get(f"/jobs/{job['id']}/result").json()
    assert res["homotopy_iterations"] == 3 and res["status"] == "success"
    assert res["max_fractional_alpha"] < 1e-3 and res["checks"]["x_h_end_m"] >= 1.8 - 1e-6


def test_worst_case_then_the_cache(live):
    client, _, _ = live
    iid = setup_patient(client, "w-wc", iv=intervention(p=(19.5, 19.5), box=((19.0, 20.0), (19.0, 20.0))))
    body = {"type": "worst_case", "patient_id": "w-wc", "intervention_id": iid, "options": {"method": "bobyqa"}}
    first, seen = wait(client, client.post("/jobs", json=body).json()["id"])
    assert first["state"] == "succeeded", first
    assert any(m and "BOBYQA evaluation" in m for m in seen)
    a = client.get(f"/jobs/{first['id']}/result").json()
    # The worst point of [19°, 20°]² is p_pre itself: the worst outcome is today's gait.
    assert a["p_worst_deg"] == pytest.approx([20.0, 20.0], abs=0.05)
    assert a["phi_worst"] == pytest.approx(a["phi_preop"], rel=1e-5)
    assert a["verdict"] == "not recommended" and a["lower_level_solves"] > 5
    roles = {s["role"] for s in client.get(f"/jobs/{first['id']}/solutions").json()}
    assert {"preop", "nominal", "worst", "solve"} <= roles
    second, _ = wait(client, client.post("/jobs", json=body).json()["id"])
    b = client.get(f"/jobs/{second['id']}/result").json()
    assert b["p_worst_deg"] == a["p_worst_deg"] and b["phi_worst"] == pytest.approx(a["phi_worst"], rel=1e-9)
    assert b["lower_level_solves"] == 0 and b["cache_hits"] >= a["upper_level_evaluations"]


def test_a_sweep_fans_out_in_parts(live):
    client, _, env = live
    # The same patient in two clinics (two solution caches): clinic B's sweep runs in one piece,
    # clinic A's in two parts, each computed afresh from its own pre-operative solve.
    other = {"Authorization": f"Bearer {create_key(env['DATABASE_URL'], 'clinic-b')}"}
    runs = {}
    for parts, headers in ((2, {}), (1, other)):
        r = client.post("/patients", json={"id": "w-sweep", "model": thesis_model()}, headers=headers)
        assert r.status_code == 201
        iid = client.post("/patients/w-sweep/interventions", headers=headers,
                          json=intervention(p=(19.5, 19.5), box=((19.0, 20.0), (19.0, 20.0)))).json()["id"]
        body = {"type": "sweep", "patient_id": "w-sweep", "intervention_id": iid,
                "options": {"points_per_axis": 3, "parts": parts}}
        jid = client.post("/jobs", json=body, headers=headers).json()["id"]
        t0 = time.time()
        while (job := client.get(f"/jobs/{jid}", headers=headers).json())["state"] in ("queued", "running"):
            assert time.time() - t0 < 900
            time.sleep(0.3)
        assert job["state"] == "succeeded", job
        runs[parts] = client.get(f"/jobs/{jid}/result", headers=headers).json()
    two, one = runs[2], runs[1]
    assert two["parts"] == 2 and len(two["points"]) == len(one["points"]) == 9
    # Each point claimed by one part, in grid order. (One worker process here runs the parts one
    # after the other, so the first claims the whole grid; test_sweep_parts interleaves them.)
    assert [q["index"] for q in two["points"]] == list(range(9))
    assert sorted(two["parts_points"]) == [0, 9]
    assert np.allclose([q["p"] for q in two["points"]], [q["p"] for q in one["points"]])
    # Within 0.1 %: the parts reach their points along other continuation paths (see test_worst_case).
    assert [q["value"] for q in two["points"]] == pytest.approx([q["value"] for q in one["points"]], rel=1e-3)
    assert two["worst"]["p"] == pytest.approx([20.0, 20.0])
    # Today's value, which the report's verdict quotes, is the parts' join's too.
    assert two["phi_preop"] == pytest.approx(one["phi_preop"], rel=1e-6) and two["phi_preop"] > 0.5


def _two_starts(live, job_type: str, patient: str, plan: tuple[float, float]) -> tuple[str, dict]:
    """(job id, result) of a ``job_type`` job with two starts on Ω_p = [19°, 20°]², which must succeed."""
    client, _, _ = live
    iid = setup_patient(client, patient, iv=intervention(p=plan, box=((19.0, 20.0), (19.0, 20.0))))
    body = {"type": job_type, "patient_id": patient, "intervention_id": iid, "options": {"starts": 2}}
    job, _ = wait(client, client.post("/jobs", json=body).json()["id"])
    assert job["state"] == "succeeded", job
    return job["id"], client.get(f"/jobs/{job['id']}/result").json()


def test_a_multi_start_worst_case_fans_out(live):
    _, r = _two_starts(live, "worst_case", "w-ms", (19.5, 19.5))
    assert r["parts"] == 2 and len(r["starts"]) == 2 and r["starts_agree"] is True
    assert [st["start_deg"] for st in r["starts"]] == [[19.5, 19.5], [19.0, 19.0]]
    assert r["p_worst_deg"] == pytest.approx([20.0, 20.0], abs=0.05)
    # the default upper level: the gradient, and each start's sensitivities at the plan and the answer
    assert r["method"] == "gradient" and set(r["sensitivity"]) == {"nominal", "worst"}
    assert r["sensitivity"]["worst"]["per_unit"]["objective"]["knee_left_lower"] > 0


def test_a_multi_start_best_treatment_fans_out_from_the_plan(live):
    """Each part's search, as the one-part run, starts at the plan where it lies in the range (not
    the range's centre), so the result's nominal is the plan's gait and φ."""
    jid, r = _two_starts(live, "best_treatment", "w-bt", (19.25, 19.25))
    assert r["parts"] == 2 and r["p_nominal_deg"] == pytest.approx([19.25, 19.25])
    assert r["starts"][0]["start_deg"] == pytest.approx([19.25, 19.25])
    nominal = next(s for s in live[0].get(f"/jobs/{jid}/solutions").json() if s["role"] == "nominal")
    assert nominal["objective"] == pytest.approx(r["phi_nominal"], rel=1e-9)


def test_a_failing_solve_is_a_failed_job_with_ipopts_reason(live):
    client, _, _ = live
    m = thesis_model()
    # A 5° knee range is narrower than (7.19) allows at t = 0 (2 · ln(10)/30 rad ≈ 8.8°).
    for knee in ("knee_left", "knee_right"):
        m["joints"][knee]["lower_deg"] = 115.0
    setup_patient(client, "w-fail", model=m)
    job, _ = wait(client, client.post("/jobs", json={"type": "preop", "patient_id": "w-fail"}).json()["id"])
    assert job["state"] == "failed"
    assert "Infeasible_Problem_Detected" in job["error"], job["error"]
    assert client.get(f"/jobs/{job['id']}/result").status_code == 409
    page = client.get(f"/jobs/{job['id']}/report").text
    assert 'class="verdict failed"' in page and "The analysis failed" in page
    assert "Infeasible_Problem_Detected" in page and "<svg" not in page


def test_cancel_a_running_job(live):
    client, _, env = live
    iid = setup_patient(client, "w-cancel", iv=intervention())
    # A sweep long enough (81 points) that it is still running when the cancel arrives (a worst
    # case alone can finish first).
    body = {"type": "sweep", "patient_id": "w-cancel", "intervention_id": iid, "options": {"points_per_axis": 9}}
    jid = client.post("/jobs", json=body).json()["id"]
    wait(client, jid, until=("running",))
    # While its worker lives, it renews the lease: the reaper leaves the running job alone.
    sent: list = []
    probe = Reaper(env["DATABASE_URL"], sent.append, sent.append, lease_s=LEASE_S, queued_resend_s=60.0)
    time.sleep(LEASE_S)
    assert probe.sweep().requeued == [] and sent == []
    assert client.get(f"/jobs/{jid}").json()["state"] == "running"
    assert client.delete(f"/jobs/{jid}").status_code == 202
    job, _ = wait(client, jid, timeout=120)
    assert job["state"] == "cancelled"


def test_a_killed_worker_process_loses_nothing(live):
    client, workers, env = live
    m = thesis_model()
    for knee in ("knee_left", "knee_right"):
        m["joints"][knee]["lower_deg"] = 25.0  # a p_pre nobody has solved: a cold solve to kill
    setup_patient(client, "w-kill", model=m)
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "w-kill"}).json()["id"]
    t0 = time.time()
    while "solving the pre-operative" not in (client.get(f"/jobs/{jid}").json()["progress"].get("message") or ""):
        assert time.time() - t0 < 120
        time.sleep(0.2)
    time.sleep(1.0)
    assert client.get(f"/jobs/{jid}").json()["state"] == "running"
    children = subprocess.run(["pgrep", "-P", str(workers["w"].pid)], capture_output=True, text=True).stdout.split()
    assert children, "the prefork pool has a child process"
    for pid in children:
        os.kill(int(pid), signal.SIGKILL)  # the solving process dies, as under the OOM killer
    job, _ = wait(client, jid)
    assert job["state"] == "succeeded", job
    assert job["attempts"] == 2
    res = client.get(f"/jobs/{jid}/result").json()
    assert res["status"] == "success" and res["p_deg"] == pytest.approx([25.0, 25.0])
    assert [s["role"] for s in client.get(f"/jobs/{jid}/solutions").json()].count("preop") == 1


def test_a_worker_killed_as_a_whole_mid_worst_case_loses_nothing(live):
    """SIGKILL to the worker and its pool: its message stays unacknowledged (for the visibility
    timeout, an hour), so the reaper finds the job running on no live worker and queues it again;
    the next worker resumes it from the solutions already stored."""
    client, workers, env = live
    iid = setup_patient(client, "w-reap", iv=intervention(p=(18.5, 18.5), box=((18.0, 19.0), (18.0, 19.0))))
    jid = client.post("/jobs", json={"type": "worst_case", "patient_id": "w-reap", "intervention_id": iid,
                                     "options": {"method": "bobyqa"}}).json()["id"]
    t0 = time.time()

    def evaluations() -> int:
        # Progress is written at most every 0.2 s, so "evaluation 3" itself may never be shown.
        m = re.search(r"BOBYQA evaluation (\d+)", client.get(f"/jobs/{jid}").json()["progress"].get("message") or "")
        return int(m.group(1)) if m else 0

    while evaluations() < 3:
        assert time.time() - t0 < 300 and client.get(f"/jobs/{jid}").json()["state"] in ("queued", "running")
        time.sleep(0.1)
    w = workers["w"]
    for pid in [*subprocess.run(["pgrep", "-P", str(w.pid)], capture_output=True, text=True).stdout.split(), w.pid]:
        os.kill(int(pid), signal.SIGKILL)
    w.wait()
    stored_before = len(client.get(f"/jobs/{jid}/solutions").json())
    assert stored_before >= 3 and client.get(f"/jobs/{jid}").json()["state"] == "running"
    # No worker at all: within two looks of the reaper the job is queued again, waiting for one.
    wait(client, jid, timeout=60, until=("queued",))
    workers["w"] = start_worker(env)
    job, _ = wait(client, jid)
    assert job["state"] == "succeeded" and job["attempts"] == 2, job
    res = client.get(f"/jobs/{jid}/result").json()
    assert res["cache_hits"] >= 3 and res["lower_level_solves"] < res["upper_level_evaluations"], res
    roles = [s["role"] for s in client.get(f"/jobs/{jid}/solutions").json()]
    assert roles.count("worst") == 1 and roles.count("nominal") == 1
    assert client.get("/jobs", params={"state": "running"}).json() == []


def _parts(url: str, job_id: str) -> list[JobPart]:
    with session_scope(url) as s:
        return list(s.scalars(select(JobPart).where(JobPart.job_id == job_id).order_by(JobPart.part)))


def _until(what, timeout: float, every: float = 0.1):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if v := what():
            return v
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s")


def _sweep_in_two_parts(client, pid: str, lo_deg: float, points_per_axis: int) -> str:
    """A new patient's sweep over [lo, lo + 1]° on both knees, in two parts; the job's id."""
    box = ((lo_deg, lo_deg + 1.0), (lo_deg, lo_deg + 1.0))
    iid = setup_patient(client, pid, iv=intervention(p=(lo_deg + 0.5, lo_deg + 0.5), box=box))
    body = {"type": "sweep", "patient_id": pid, "intervention_id": iid,
            "options": {"points_per_axis": points_per_axis, "parts": 2}}
    return client.post("/jobs", json=body).json()["id"]


def test_a_fanned_out_sweep_whose_worker_dies_as_a_whole_finishes(live):
    """SIGKILL to the worker and its pool while a part of a sweep runs: the part's lease goes
    stale, the reaper queues it again within a few of its intervals, and the next worker
    finishes the sweep from the points already solved."""
    client, workers, env = live
    url = env["DATABASE_URL"]
    jid = _sweep_in_two_parts(client, "w-fan-kill", 16.0, points_per_axis=4)

    def some_point_done() -> bool:
        with session_scope(url) as s:
            return s.scalar(select(func.count()).select_from(GridPoint).where(
                GridPoint.job_id == jid, GridPoint.state == "done")) >= 2

    _until(some_point_done, timeout=300)
    assert any(p.state == "running" for p in _parts(url, jid))
    w = workers["w"]
    for pid in [*subprocess.run(["pgrep", "-P", str(w.pid)], capture_output=True, text=True).stdout.split(), w.pid]:
        os.kill(int(pid), signal.SIGKILL)
    w.wait()
    killed = time.time()
    # No worker at all: the reaper (every 1 s) finds the stale lease (4 s) and queues the part again.
    _until(lambda: all(p.state in ("queued", "succeeded") for p in _parts(url, jid)), timeout=LEASE_S + 5)
    requeued_after = time.time() - killed
    assert "queued again" in client.get(f"/jobs/{jid}").json()["progress"]["message"]
    workers["w"] = start_worker(env)
    job, _ = wait(client, jid, timeout=600)
    assert job["state"] == "succeeded", job
    res = client.get(f"/jobs/{jid}/result").json()
    assert len(res["points"]) == 16 and [q["index"] for q in res["points"]] == list(range(16))
    assert max(p.attempts for p in _parts(url, jid)) == 2
    assert requeued_after <= LEASE_S + 5, requeued_after


def test_a_part_that_always_kills_its_worker_fails_after_its_cap(live):
    """Each time a part runs, its process is SIGKILLed (as by the OOM killer): Celery redelivers
    it, the next process takes the dead owner's lease over, and after MAX_ATTEMPTS the part
    fails with the reason, and so does the job — it is not redelivered for ever."""
    client, workers, env = live
    url = env["DATABASE_URL"]
    jid = _sweep_in_two_parts(client, "w-fan-die", 15.0, points_per_axis=3)
    killed: set[int] = set()
    t0 = time.time()
    while client.get(f"/jobs/{jid}").json()["state"] in ("queued", "running"):
        assert time.time() - t0 < 600
        for p in _parts(url, jid):
            if p.state == "running" and p.lease_owner and (pid := owner_pid(p.lease_owner)) not in killed:
                killed.add(pid)
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.05)
    job = client.get(f"/jobs/{jid}").json()
    assert job["state"] == "failed", job
    assert "lost 3 times; not retried again" in job["error"], job["error"]
    assert [p.state for p in _parts(url, jid)] == ["failed", "failed"]
    assert [p.attempts for p in _parts(url, jid)] == [3, 3]
    assert len(killed) == 6 and workers["w"].poll() is None  # the pool replaced each child


def test_a_job_over_its_time_limit_fails_with_time_limit(live):
    client, workers, env = live
    stop_worker(workers["w"])
    quick = start_worker({**env, "GAITPLAN_MAX_JOB_S": "3"})
    try:
        iid = setup_patient(client, "w-slow", iv=intervention(p=(17.5, 17.5), box=((17.0, 18.0), (17.0, 18.0))))
        body = {"type": "worst_case", "patient_id": "w-slow", "intervention_id": iid, "options": {"method": "bobyqa"}}
        job, _ = wait(client, client.post("/jobs", json=body).json()["id"], timeout=300)
    finally:
        stop_worker(quick)
        workers["w"] = start_worker(env)
    assert job["state"] == "failed" and job["error"].startswith("time limit"), job


def test_the_soft_time_limit_inside_a_c_call_is_still_the_time_limit():
    """Celery's soft limit raised while CasADi hands a DM to numpy comes out as a SystemError
    ("returned a result with an exception set") whose context is the limit: the job is failed for
    its time limit, not as an internal error (seen in the time-limit test under load)."""
    from celery.exceptions import SoftTimeLimitExceeded

    from worker.runner import _from_time_limit

    try:
        try:
            raise SoftTimeLimitExceeded()
        except SoftTimeLimitExceeded:
            raise SystemError("<function DM.__array__> returned a result with an exception set")  # noqa: B904
    except SystemError as e:
        assert _from_time_limit(e)
    assert not _from_time_limit(SystemError("a bug")) and not _from_time_limit(ValueError("p: bad"))
