"""The service probe's findings, each as a regression test, on SQLite and Postgres: erasing a
patient, signed-link tokens, concurrent Idempotency-Keys, file modes, security headers, chunked
bodies, the audit of refused requests and failed authentications, strict types, bounded ids,
error locations, and authentication before the body."""

from __future__ import annotations

import json
import stat
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from service import lifecycle
from service.app import create_app
from service.models import (
    AuditEvent,
    AuthFailure,
    GridPoint,
    Intervention,
    Job,
    JobPart,
    JobSolution,
    MeasuredGaitRow,
    Patient,
    PatientVersion,
    Solution,
)
from service.settings import Settings
from service.storage import create_key, link, session_scope, store_solution
from solver.ocp.solution import GaitSolution, PhaseTrajectory

from .service_helpers import fresh_database, intervention, reset_postgres, served, thesis_model

MARK = 31.4159265
"""An upper-body mass no other patient has: its digits in the database file are this patient's data."""


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)], scope="module")
def svc(request, tmp_path_factory):
    url = fresh_database(request.param, tmp_path_factory)
    queued: list[str] = []
    app = create_app(Settings(DATABASE_URL=url, max_auth_failures=10_000), enqueue=queued.append)
    keys = {"a": create_key(url, "clinic-a"), "b": create_key(url, "clinic-b"),
            "a-admin": create_key(url, "clinic-a", admin=True)}
    with TestClient(app) as client:
        yield client, keys, url, app, queued
    if request.param == "postgres":
        reset_postgres(url)


def h(key: str, **extra: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}", **extra}


def solution(p: list[float], family: str) -> GaitSolution:
    ph = [PhaseTrajectory(t=[0.0, 0.4 * (k + 1)], x=[[0.1] * 14] * 2, u=[[0.0] * 4] * 2,
                          ground_reaction=[[0.0, 300.0]] * 2, passive=[[0.0] * 4] * 2, stance=s)
          for k, s in enumerate(("right", "left"))]
    return GaitSolution(status="success", reason="Solve_Succeeded", p=p, parameters=["knee_left_lower",
                        "knee_right_lower"], bounds=[0.0] * 8, objective=0.3, T1=0.4, T2=0.8, effort=0.2,
                        iterations=5, wall_s=0.1, max_constraint_violation=1e-9, phases=ph, x_end_plus=[0.0] * 14,
                        n_intervals=1, family=family)


def finished_job(client, key: str, url: str, pid: str, mass: float = 50.0) -> tuple[str, list[int]]:
    """A patient with a predict job that ran as a worker runs it (lifecycle.start … finish) and
    stored its solutions; (job id, solution ids)."""
    model = thesis_model()
    model["segments"]["upper_body"]["mass_kg"] = mass
    assert client.post("/patients", json={"id": pid, "model": model}, headers=h(key)).status_code == 201
    iid = client.post(f"/patients/{pid}/interventions", json=intervention(), headers=h(key)).json()["id"]
    jid = client.post("/jobs", json={"type": "predict", "patient_id": pid, "intervention_id": iid},
                      headers=h(key)).json()["id"]
    unit = lifecycle.Unit(jid)
    got = lifecycle.start(url, unit, lease_s=60)
    assert isinstance(got, lifecycle.Started)
    ids = []
    with session_scope(url) as s:
        for role, p in (("preop", [0.3, 0.3]), ("nominal", [0.1, 0.1])):
            sid = store_solution(s, got.job.tenant_id, pid, solution(p, f"fam-{pid}"))
            link(s, jid, sid, role)
            ids.append(sid)
        s.add(JobPart(job_id=jid, part=0, parts=1, state="succeeded"))
        s.add(GridPoint(job_id=jid, point=0, state="done"))
    assert lifecycle.finish(url, unit, lifecycle.JobState.succeeded,
                            result={"status": "success", "p_deg": [5.0, 5.0], "objective": 0.3})
    return jid, ids


def rows_of(url: str, tenant: str, pid: str, jid: str) -> dict[str, int]:
    with session_scope(url) as s:
        return {
            "patients": s.scalar(select(func.count()).select_from(Patient).where(Patient.tenant_id == tenant,
                                                                                 Patient.id == pid)),
            "interventions": s.scalar(select(func.count()).select_from(Intervention).where(
                Intervention.patient_id == pid, Intervention.tenant_id == tenant)),
            "jobs": s.scalar(select(func.count()).select_from(Job).where(Job.patient_id == pid,
                                                                         Job.tenant_id == tenant)),
            "solutions": s.scalar(select(func.count()).select_from(Solution).where(Solution.patient_id == pid,
                                                                                   Solution.tenant_id == tenant)),
            "links": s.scalar(select(func.count()).select_from(JobSolution).where(JobSolution.job_id == jid)),
            "parts": s.scalar(select(func.count()).select_from(JobPart).where(JobPart.job_id == jid)),
            "points": s.scalar(select(func.count()).select_from(GridPoint).where(GridPoint.job_id == jid)),
        }


def test_erasing_a_patient_erases_everything_derived_from_it(svc):
    client, keys, url, _, _ = svc
    a = keys["a"]
    jid, sids = finished_job(client, a, url, "erase-1", mass=MARK)
    keep, keep_sids = finished_job(client, a, url, "keep-1")
    link_url = client.post(f"/jobs/{jid}/report-link", headers=h(a)).json()["url"]
    routes = [f"/jobs/{jid}", f"/jobs/{jid}/result", f"/jobs/{jid}/solutions", f"/jobs/{jid}/report",
              f"/jobs/{jid}/export.zip", *[f"/solutions/{i}{x}" for i in sids
                                            for x in ("", ".csv", "/export.mot", "/model.bioMod")]]
    assert all(client.get(r, headers=h(a)).status_code == 200 for r in routes)
    assert client.get(link_url).status_code == 200
    assert client.delete("/patients/erase-1", headers=h(a)).status_code == 204
    for r in routes:
        assert client.get(r, headers=h(a)).status_code == 404, r
    assert client.get(link_url).status_code == 404  # the signed link finds nothing
    assert jid not in [j["id"] for j in client.get("/jobs", headers=h(a)).json()]
    assert set(rows_of(url, "clinic-a", "erase-1", jid).values()) == {0}
    # The other patient of the clinic is untouched, warm starts and all.
    assert rows_of(url, "clinic-a", "keep-1", keep) == {"patients": 1, "interventions": 1, "jobs": 1,
                                                        "solutions": 2, "links": 2, "parts": 1, "points": 1}
    assert all(client.get(f"/solutions/{i}", headers=h(a)).status_code == 200 for i in keep_sids)
    if url.startswith("sqlite"):  # secure_delete and a checkpoint: the bytes are gone from the files
        db = Path(url.removeprefix("sqlite:///"))
        for f in (db, db.with_name(db.name + "-wal")):
            if f.exists():
                assert str(MARK).encode() not in f.read_bytes(), f


def test_a_patient_with_an_active_job_is_not_erased_until_it_is_cancelled(svc):
    client, keys, url, _, _ = svc
    a = keys["a"]
    assert client.post("/patients", json={"id": "busy-1", "model": thesis_model()}, headers=h(a)).status_code == 201
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "busy-1"}, headers=h(a)).json()["id"]
    r = client.delete("/patients/busy-1", headers=h(a))
    assert r.status_code == 409 and f"DELETE /jobs/{jid}" in r.text
    assert client.delete(f"/jobs/{jid}", headers=h(a)).json()["state"] == "cancelled"
    assert client.delete("/patients/busy-1", headers=h(a)).status_code == 204
    assert client.get(f"/jobs/{jid}", headers=h(a)).status_code == 404


def test_a_bad_link_token_is_a_404_whether_the_job_exists_or_not(svc):
    client, keys, url, _, _ = svc
    jid, _ = finished_job(client, keys["a"], url, "tok-1")
    ghost = "00000000-0000-0000-0000-000000000000"
    for token in ("%C2%B2.x", "²³.x", "1.x", "99999999999.abc", "x" * 150, "..", "-1.0", "1e9.00",
                  "9999999999.%C3%A9", "9999999999.%FF", "9999999999." + "é" * 64):
        answers = []
        for job in (jid, ghost):
            for route in ("report", "export.zip"):
                r = client.get(f"/jobs/{job}/{route}?token={token}")
                answers.append((r.status_code, r.headers["content-type"], r.json()["detail"]))
        assert len(set(answers)) == 1 and answers[0][0] == 404, (token, answers)
    with session_scope(url) as s:
        seen = s.scalars(select(AuthFailure).where(AuthFailure.reason == "bad or expired link")).all()
    assert len(seen) >= 44 and {f.tenant_id for f in seen} >= {"clinic-a", None}


def test_a_link_dies_with_the_key_that_made_it(svc):
    """A key revoked (a clinician who left, a key that leaked) voids the report links it made;
    another key's links keep working."""
    from sqlalchemy import update

    from service.models import ApiKey
    from service.storage import hash_key

    client, keys, url, _, _ = svc
    jid, _ = finished_job(client, keys["a"], url, "link-key-1")
    leaving = create_key(url, "clinic-a")
    mine = client.post(f"/jobs/{jid}/report-link", headers=h(leaving)).json()["url"]
    theirs = client.post(f"/jobs/{jid}/report-link", headers=h(keys["a"])).json()["url"]
    assert client.get(mine).status_code == 200 and client.get(theirs).status_code == 200
    with session_scope(url) as s:
        s.execute(update(ApiKey).where(ApiKey.key_hash == hash_key(leaving)).values(revoked=True))
    assert client.get(mine).status_code == 404
    assert client.get(mine.replace("/report?", "/export.zip?")).status_code == 404
    assert client.get(theirs).status_code == 200


def test_old_refusals_and_audit_rows_are_pruned_by_their_retention(svc):
    import datetime as dt

    from service.models import AuditEvent
    from service.retention import prune

    _, _, url, _, _ = svc
    old = dt.datetime.now(dt.UTC) - dt.timedelta(days=100)
    with session_scope(url) as s:
        s.add(AuthFailure(client="10.0.0.9", method="GET", path="/patients", reason="invalid or revoked key", at=old))
        for at in (old, dt.datetime.now(dt.UTC)):
            s.add(AuditEvent(tenant_id="clinic-a", key_id=1, action="read", route="/patients", resource_ids={},
                             status=200, at=at))
    kept = prune(url, 90.0, None)
    assert kept["auth_failures"] >= 1 and "audit_events" not in kept
    with session_scope(url) as s:
        assert not s.scalars(select(AuthFailure).where(AuthFailure.at < old + dt.timedelta(days=1))).all()
        assert s.scalars(select(AuditEvent).where(AuditEvent.at < old + dt.timedelta(days=1))).all()
    assert prune(url, 90.0, 30.0)["audit_events"] >= 1
    with session_scope(url) as s:
        assert not s.scalars(select(AuditEvent).where(AuditEvent.at < old + dt.timedelta(days=1))).all()
        assert s.scalars(select(AuditEvent)).first() is not None  # the recent rows stay


def test_a_cancel_does_not_overwrite_a_start_that_came_first(svc):
    """The API read the job queued; a worker started it before the cancel's write: the job stays
    running, asked to stop, instead of showing cancelled while the worker computes."""
    client, keys, url, _, _ = svc
    a = keys["a"]
    assert client.post("/patients", json={"id": "race-1", "model": thesis_model()}, headers=h(a)).status_code == 201
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "race-1"}, headers=h(a)).json()["id"]
    with session_scope(url) as s:
        job = s.get(Job, jid)
        assert job is not None and job.state == lifecycle.JobState.queued
        assert isinstance(lifecycle.start(url, lifecycle.Unit(jid), lease_s=60), lifecycle.Started)
        lifecycle.cancel(s, job)
        assert job.state == lifecycle.JobState.running and job.cancel_requested
    assert client.get(f"/jobs/{jid}", headers=h(a)).json()["state"] == "running"
    assert lifecycle.finish(url, lifecycle.Unit(jid), lifecycle.JobState.cancelled)


def test_a_job_that_finishes_before_the_cancel_writes_stays_finished_and_is_not_asked_to_stop(svc):
    """The API read the job running; its worker finished it before the cancel's write: the job
    stays succeeded, with no stop request, and the caller is told (409 from the route)."""
    client, keys, url, _, _ = svc
    a = keys["a"]
    assert client.post("/patients", json={"id": "race-2", "model": thesis_model()}, headers=h(a)).status_code == 201
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "race-2"}, headers=h(a)).json()["id"]
    assert isinstance(lifecycle.start(url, lifecycle.Unit(jid), lease_s=60), lifecycle.Started)
    with session_scope(url) as s:
        job = s.get(Job, jid)
        assert job is not None and job.state == lifecycle.JobState.running
        assert lifecycle.finish(url, lifecycle.Unit(jid), lifecycle.JobState.succeeded)
        lifecycle.cancel(s, job)
        assert job.state == lifecycle.JobState.succeeded and not job.cancel_requested
    r = client.delete(f"/jobs/{jid}", headers=h(a))
    assert r.status_code == 409 and "succeeded" in r.json()["detail"]


def test_concurrent_posts_with_one_idempotency_key_get_one_job(svc):
    _, keys, url, app, queued = svc
    a = keys["a"]
    with served(app) as base:
        assert httpx.post(f"{base}/patients", json={"id": "idem-c", "model": thesis_model()},
                          headers=h(a)).status_code == 201
        for attempt in range(3):
            key = f"same-{attempt}"

            def post(_: int, key: str = key) -> httpx.Response:
                return httpx.post(f"{base}/jobs", json={"type": "preop", "patient_id": "idem-c"},
                                  headers=h(a, **{"Idempotency-Key": key}), timeout=30)

            with ThreadPoolExecutor(6) as pool:
                answers = list(pool.map(post, range(6)))
            assert [r.status_code for r in answers] == [202] * 6, [r.text for r in answers]
            ids = {r.json()["id"] for r in answers}
            assert len(ids) == 1 and queued.count(ids.pop()) == 1


def test_the_sqlite_files_are_the_owners_only(tmp_path):
    from service.cli import _data_dir
    from service.storage import migrate

    data = _data_dir(str(tmp_path / "data"))
    url = f"sqlite:///{data / 'gaitplan.db'}"
    migrate(url)
    client = TestClient(create_app(Settings(DATABASE_URL=url), enqueue=lambda _: None))
    key = create_key(url, "clinic-a")
    assert client.post("/patients", json={"id": "m-1", "model": thesis_model()}, headers=h(key)).status_code == 201
    files = [data / "gaitplan.db", data / "gaitplan.db-wal", data / "gaitplan.db-shm"]
    assert all(f.exists() for f in files)
    assert {oct(stat.S_IMODE(f.stat().st_mode)) for f in files} == {"0o600"}
    assert oct(stat.S_IMODE(data.stat().st_mode)) == "0o700"


def test_a_backup_by_another_process_keeps_the_services_wal_and_writes(tmp_path):
    """An outside reader (``sqlite3 gaitplan.db .backup``, here Python's sqlite3 in another process)
    while the service holds connections: it must not take itself for the last user and delete the
    WAL, which lost the writes committed after it (an IT reviewer's finding)."""
    import subprocess
    import sys

    from sqlalchemy import text

    from service.storage import engine_for

    db = tmp_path / "gaitplan.db"
    eng = engine_for(f"sqlite:///{db}")
    one = eng.connect()
    one.execute(text("create table t (x integer)"))
    one.execute(text("insert into t values (1)"))
    one.commit()
    two = eng.connect()  # a second pooled connection: the connect hook runs again
    two.execute(text("select 1")).all()
    outside = ("import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); b = sqlite3.connect(sys.argv[2]); "
               "c.backup(b); b.close(); print(c.execute('select count(*) from t').fetchone()[0]); c.close()")
    run = subprocess.run([sys.executable, "-c", outside, str(db), str(tmp_path / "copy.db")],
                         capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "1"
    assert (tmp_path / "gaitplan.db-wal").exists()
    one.execute(text("insert into t values (2)"))
    one.commit()
    one.close()
    two.close()
    eng.dispose()
    count = "import sqlite3, sys; print(sqlite3.connect(sys.argv[1]).execute('select count(*) from t').fetchone()[0])"
    assert subprocess.run([sys.executable, "-c", count, str(db)], capture_output=True, text=True,
                          check=True).stdout.strip() == "2"


def test_security_headers_on_every_answer(svc):
    client, keys, url, _, _ = svc
    jid, _ = finished_job(client, keys["a"], url, "hdr-1")
    for path, auth in ((f"/jobs/{jid}/report", True), (f"/jobs/{jid}", True), ("/patients/hdr-1", True),
                       (f"/jobs/{jid}/export.zip", True), ("/patients", False), ("/health", False)):
        r = client.get(path, headers=h(keys["a"]) if auth else {})
        assert r.headers["x-content-type-options"] == "nosniff", path
        assert r.headers["referrer-policy"] == "no-referrer" and r.headers["x-frame-options"] == "DENY"
        assert "frame-ancestors 'none'" in r.headers["content-security-policy"]
        assert r.headers["cache-control"] == "no-store", path
    report = client.get(f"/jobs/{jid}/report", headers=h(keys["a"])).headers["content-security-policy"]
    assert report.startswith("default-src 'none'") and "script-src" not in report  # the report runs no script
    docs = client.get("/docs").headers["content-security-policy"]
    assert "script-src 'self'" in docs and "http" not in docs


def test_a_chunked_body_over_the_limit_is_413(svc):
    client, keys, _, _, _ = svc

    def chunks():
        yield b'{"id": "chunk-1", "model": '
        for _ in range(30):
            yield b" " * 50_000

    r = client.post("/patients", content=chunks(), headers=h(keys["a"], **{"content-type": "application/json"}))
    assert r.status_code == 413 and "GAITPLAN_MAX_BODY_BYTES" in r.text


def test_refused_bodies_and_failed_authentications_are_recorded(svc):
    client, keys, url, _, _ = svc
    a = h(keys["a"], **{"content-type": "application/json"})
    assert client.post("/patients", content=b"{not json", headers=a).status_code in (400, 422)
    assert client.post("/patients", content=b"[" * 50_000 + b"]" * 50_000, headers=a).status_code == 400
    assert client.post("/patients", content=b" " * 1_100_000, headers=a).status_code == 413
    assert client.post("/patients", json={"id": "x"}, headers=a).status_code == 422
    events = client.get("/audit", params={"limit": 20}, headers=h(keys["a-admin"])).json()
    statuses = [e["status"] for e in events if e["route"] == "/patients" and e["action"] == "create"]
    assert {400, 413, 422} <= set(statuses), statuses
    wrong = "gp_" + "x" * 43
    with session_scope(url) as s:
        before = s.scalar(select(func.max(AuthFailure.id))) or 0
    for path in ("/patients", "/jobs", "/audit"):
        assert client.get(path, headers=h(wrong)).status_code == 401
    assert client.get("/patients").status_code == 401
    with session_scope(url) as s:
        rows = s.scalars(select(AuthFailure).where(AuthFailure.id > before).order_by(AuthFailure.id)).all()
        missing = s.scalar(select(func.count()).select_from(AuthFailure).where(AuthFailure.reason == "missing API key"))
    # Every guess is a row; a missing key is one row per client and window (no flood of rows).
    assert [r.reason for r in rows if r.reason != "missing API key"] == ["invalid or revoked key"] * 3
    assert missing >= 1 and all(r.client and r.at for r in rows)
    assert [r.path for r in rows][:3] == ["/patients", "/jobs", "/audit"]
    with session_scope(url) as s:  # the key itself is nowhere in the database
        dump = json.dumps([[getattr(r, c) for c in ("client", "method", "path", "reason")]
                           for r in s.scalars(select(AuthFailure))])
        assert "x" * 20 not in dump


def test_failed_authentications_are_rate_limited(tmp_path):
    from service.storage import migrate

    url = f"sqlite:///{tmp_path / 'gaitplan.db'}"
    migrate(url)
    key = create_key(url, "clinic-a")
    client = TestClient(create_app(Settings(DATABASE_URL=url, max_auth_failures=5, auth_failure_window_s=2.0),
                                   enqueue=lambda _: None))
    assert client.get("/patients", headers=h(key)).status_code == 200
    for _ in range(5):
        assert client.get("/patients", headers=h("gp_guess")).status_code == 401
    r = client.get("/patients", headers=h(key))  # even the right key, until the window has passed
    assert r.status_code == 429 and 1 <= int(r.headers["retry-after"]) <= 3
    for _ in range(3):  # a missing key is not a guess and does not extend the block
        client.get("/patients")
    time.sleep(2.1)
    assert client.get("/patients", headers=h(key)).status_code == 200
    with session_scope(url) as s:
        assert s.scalar(select(func.count()).select_from(AuthFailure).where(AuthFailure.reason == "rate limited")) >= 1


def test_strict_types_in_every_request_body(svc):
    client, keys, _, _, _ = svc
    admin = h(keys["a-admin"])
    for bad in ("yes", 1, "true", None):
        r = client.post("/keys", json={"admin": bad}, headers=admin)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "admin"], (bad, r.text)
    assert all(not k["admin"] or k["id"] == 3 for k in client.get("/keys", headers=admin).json())
    a = h(keys["a"])
    m = thesis_model()
    assert client.post("/patients", json={"id": "st-1", "model": m}, headers=a).status_code == 201
    iid = client.post("/patients/st-1/interventions", json=intervention(), headers=a).json()["id"]
    for opts, field in (({"points_per_axis": "3"}, "points_per_axis"), ({"parts": True}, "parts"),
                        ({"points_per_axis": 3.0}, "points_per_axis")):
        r = client.post("/jobs", json={"type": "sweep", "patient_id": "st-1", "intervention_id": iid,
                                       "options": opts}, headers=a)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "options", field], r.text
    for body in ({**intervention(), "p_nominal_deg": ["5", "5"]}, {**intervention(), "box_deg": [[0, "10"], [0, 10]]}):
        r = client.post("/patients/st-1/interventions", json=body, headers=a)
        assert r.status_code == 422, r.text
    # Options that do not apply to the type are refused, naming them.
    for kind, opts in (("preop", {"starts": 2}), ("predict", {"steps": 3}), ("sweep", {"starts": 2}),
                       ("worst_case", {"points_per_axis": 3})):
        body = {"type": kind, "patient_id": "st-1", "options": opts}
        body |= {} if kind == "preop" else {"intervention_id": iid}
        r = client.post("/jobs", json=body, headers=a)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"][:2] == ["body", "options"], (kind, r.text)
        assert r.json()["detail"][0]["type"] == "extra_forbidden"
    r = client.post("/jobs", json={"type": "preop", "patient_id": "st-1", "intervention_id": iid}, headers=a)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "intervention_id"]  # takes none


def test_ids_are_bounded_and_not_echoed_at_length(svc):
    client, keys, _, _, _ = svc
    a = h(keys["a"])
    assert client.post("/patients", json={"id": "id-1", "model": thesis_model()}, headers=a).status_code == 201
    for iid in ("x" * 500_000, "../../etc", "a" * 37):
        r = client.post("/jobs", json={"type": "predict", "patient_id": "id-1", "intervention_id": iid}, headers=a)
        assert r.status_code == 422 and len(r.content) < 2_000, (iid[:20], r.status_code, len(r.content))
        assert r.json()["detail"][0]["loc"] == ["body", "intervention_id"]
    r = client.post("/jobs", json={"type": "predict", "patient_id": "id-1",
                                   "intervention_id": "00000000-0000-0000-0000-000000000000"}, headers=a)
    assert r.status_code == 404


@pytest.mark.parametrize(("body", "loc"), [
    (intervention(box=((0.0, 10.0), (0.0, 200.0))), ["body", "box_deg"]),
    (intervention(box=((-300.0, 10.0), (0.0, 10.0))), ["body", "box_deg"]),
    (intervention(p=(5.0, 5.0), box=((6.0, 10.0), (0.0, 10.0))), ["body", "p_nominal_deg"]),
    ({"parameters": ["knee_left_tau_max"], "p_nominal": [150.0], "box": [[100.0, 1e6]]}, ["body", "box"]),
    ({"parameters": ["knee_left_lower", "nonsense"], "p_nominal_deg": [5, 5], "box_deg": [[0, 10], [0, 10]]},
     ["body", "parameters"]),
])
def test_errors_name_the_field_they_are_about(svc, body, loc):
    client, keys, _, _, _ = svc
    a = h(keys["a"])
    client.post("/patients", json={"id": "loc-1", "model": thesis_model()}, headers=a)
    r = client.post("/patients/loc-1/interventions", json=body, headers=a)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][:2] == loc, r.text


def test_a_request_without_a_key_is_401_whatever_its_body(svc):
    client, _, _, _, _ = svc
    ct = {"content-type": "application/json"}
    for body in (b"{not json", b"[" * 50_000 + b"]" * 50_000, json.dumps({"id": 5}).encode(), b" " * 1_100_000):
        for path in ("/patients", "/jobs", "/patients/p-1/interventions"):
            r = client.post(path, content=body, headers=ct)
            assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer", (path, r.status_code)
    with session_scope(client.app.state.settings.db_url()) as s:
        assert s.scalar(select(func.count()).select_from(AuditEvent).where(AuditEvent.status == 401)) == 0


def _erased_while(monkeypatch, module: object, name: str, url: str, tenant: str, patient_id: str) -> None:
    """``module.name`` erases the patient (another request's DELETE, committed) before it runs:
    the moment between a route's lookup of the patient and its commit."""
    from service.erasure import erase_patient

    real = getattr(module, name)

    def erasing_first(*args: object, **kwargs: object) -> object:
        with session_scope(url) as s:
            erase_patient(s, tenant, patient_id)
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, erasing_first)


@pytest.mark.parametrize("what", ["gait", "intervention", "new version"])
def test_a_write_that_races_the_patients_erasure_stores_nothing_and_is_a_404(svc, monkeypatch, tmp_path, what):
    """A recording parsed, an intervention checked or a model built while the patient is erased:
    404, no row of it left for the next child given that pseudonym (not 201 and an orphan row that
    the next registration inherits; not a 500 from the update of a deleted row)."""
    from service.routes import gaits as gait_routes
    from service.routes import patients as patient_routes

    from .gait_files import synthetic, write_csv

    client, keys, url, _, _ = svc
    a = keys["a"]
    pid = f"erase-race-{what.replace(' ', '-')}"
    assert client.post("/patients", json={"id": pid, "model": thesis_model()}, headers=h(a)).status_code == 201
    if what == "gait":
        _erased_while(monkeypatch, gait_routes, "read_gait", url, "clinic-a", pid)
        csv = write_csv(synthetic(), tmp_path / "walk.csv")
        r = client.post(f"/patients/{pid}/gaits", headers=h(a),
                        files={"file": ("walk.csv", csv.read_bytes(), "text/csv")})
    elif what == "intervention":
        _erased_while(monkeypatch, patient_routes, "check_intervention", url, "clinic-a", pid)
        r = client.post(f"/patients/{pid}/interventions", json=intervention(), headers=h(a))
    else:
        _erased_while(monkeypatch, patient_routes, "add_version", url, "clinic-a", pid)
        r = client.put(f"/patients/{pid}", json={"model": thesis_model()}, headers=h(a))
    assert r.status_code == 404, r.text
    monkeypatch.undo()
    with session_scope(url) as s:
        for table in (MeasuredGaitRow, Intervention, PatientVersion, Patient):
            assert s.scalar(select(func.count()).select_from(table).where(table.tenant_id == "clinic-a",
                                                                          table.patient_id == pid
                                                                          if table is not Patient else
                                                                          table.id == pid)) == 0, table
    assert client.post("/patients", json={"id": pid, "model": thesis_model()}, headers=h(a)).status_code == 201
    assert client.get(f"/patients/{pid}/gaits", headers=h(a)).json() == []
    assert client.get(f"/patients/{pid}/interventions", headers=h(a)).json() == []
    assert len(client.get(f"/patients/{pid}/versions", headers=h(a)).json()) == 1


def test_an_erased_patients_solution_ids_are_never_given_to_another(svc):
    """The newest solutions erased, the next child's are stored under new ids: an old
    /solutions/{id} link finds nothing, never another child's gait (SQLite without AUTOINCREMENT
    gave the largest id + 1 again)."""
    client, keys, url, _, _ = svc
    a = keys["a"]
    _, erased = finished_job(client, a, url, "ids-erased")
    assert client.delete("/patients/ids-erased", headers=h(a)).status_code == 204
    _, fresh = finished_job(client, a, url, "ids-next")
    assert min(fresh) > max(erased)
    for sid in erased:
        assert client.get(f"/solutions/{sid}", headers=h(a)).status_code == 404


def test_a_job_that_crashes_says_so_without_the_workers_traceback(svc):
    """A job whose stored request the runner cannot read (a row damaged outside the service): failed,
    its error names the exception, and the traceback with the code's paths stays in the worker's log."""
    from worker.runner import run_job

    client, keys, url, _, queued = svc
    a = keys["a"]
    assert client.post("/patients", json={"id": "crash", "model": thesis_model()}, headers=h(a)).status_code == 201
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "crash"}, headers=h(a)).json()["id"]
    with session_scope(url) as s:
        s.get(Job, jid).request = {}
    run_job(queued.pop(), Settings(DATABASE_URL=url))
    job = client.get(f"/jobs/{jid}", headers=h(a)).json()
    assert job["state"] == "failed" and job["error"].startswith("internal error: the job's stored request cannot "
                                                                "be read (UnreadableRequest"), job["error"]
    assert "Traceback (most recent" not in job["error"] and 'File "' not in job["error"] and "\n" not in job["error"]

    # The API reads the row too: a 409 naming the fields, never a 500, nor the values stored.
    for path in ("solutions", "report", "export.zip"):
        r = client.get(f"/jobs/{jid}/{path}", headers=h(a))
        assert r.status_code == 409 and "stored request cannot be read (at model)" in r.json()["detail"], (path, r.text)
