"""The clinic's data through the API, on SQLite and Postgres: a patient from its physical exam,
its model versions, measured gaits uploaded as C3D/.mot/CSV (tenant-scoped, audited, erased with
the patient), and calibrate jobs submitted against them. The calibration itself runs in a real
worker in tests/test_service_worker.py."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from service import lifecycle
from service.app import create_app
from service.models import AuditEvent, Job, MeasuredGaitRow, Patient, PatientVersion
from service.settings import Settings
from service.storage import create_key, migrate, session_scope

from .gait_files import synthetic, write_c3d, write_csv, write_mot
from .service_helpers import fresh_database, reset_postgres, thesis_model

EXAM = {"age_years": 9, "sex": "female", "body_mass_kg": 28.5, "height_m": 1.32,
        "knee_flexion_contracture_deg": {"left": 15, "right": 5}, "popliteal_angle_deg": {"left": 60, "right": 45},
        "gmfcs": "II", "topography": "unilateral_left", "notes": "left hemiplegia"}


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)], scope="module")
def svc(request, tmp_path_factory):
    url = fresh_database(request.param, tmp_path_factory)
    queued: list[str] = []
    app = create_app(Settings(DATABASE_URL=url, max_auth_failures=10_000, max_upload_bytes=400_000),
                     enqueue=queued.append)
    keys = {"a": create_key(url, "clinic-a"), "b": create_key(url, "clinic-b")}
    with TestClient(app) as client:
        yield client, keys, url, queued
    if request.param == "postgres":
        reset_postgres(url)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("gaits")
    g = synthetic()
    return {"c3d": write_c3d(g, d / "walk01.c3d"), "mot": write_mot(g, d / "walk01.mot"),
            "csv": write_csv(g, d / "walk01.csv"), "no-events.c3d": write_c3d(g, d / "noev.c3d", events=False),
            "no-unit.mot": write_mot(g, d / "nounit.mot", in_degrees=None),
            "gap.c3d": write_c3d(g, d / "gap.c3d", gap=(150, 160))}


def h(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def count(url: str, table, **where) -> int:
    with session_scope(url) as s:
        q = select(func.count()).select_from(table)
        for k, v in where.items():
            q = q.where(getattr(table, k) == v)
        return s.scalar(q)


def upload(client, key: str, pid: str, path: Path, name: str | None = None):
    return client.post(f"/patients/{pid}/gaits", headers=h(key),
                       files={"file": (name or path.name, path.read_bytes(), "application/octet-stream")})


def test_a_patient_from_its_exam(svc):
    client, keys, url, _ = svc
    r = client.post("/patients", json={"id": "exam-1", "exam": EXAM}, headers=h(keys["a"]))
    assert r.status_code == 201, r.text
    out = client.get("/patients/exam-1", headers=h(keys["a"])).json()
    assert out["exam"]["gmfcs"] == "II" and out["exam"]["popliteal_angle_deg"] == {"left": 60.0, "right": 45.0}
    m = out["model"]
    assert sum(s["mass_kg"] for s in m["segments"].values()) == pytest.approx(28.5)
    assert (m["joints"]["knee_left"]["lower_deg"], m["joints"]["knee_right"]["lower_deg"]) == pytest.approx((15, 5))
    assert out["version"] == 1 and out["p_preop_deg"] == pytest.approx([15.0, 5.0])
    versions = client.get("/patients/exam-1/versions", headers=h(keys["a"])).json()
    assert [(v["version"], v["source"]) for v in versions] == [(1, "exam")]


@pytest.mark.parametrize("body, loc", [
    ({"exam": {**EXAM, "age_years": 1}}, ["body", "exam", "age_years"]),
    ({"exam": {**EXAM, "knee_flexion_contracture_deg": {"left": 5}}},
     ["body", "exam", "knee_flexion_contracture_deg", "right"]),
    ({"exam": {**EXAM, "name_of_child": "Ann"}}, ["body", "exam", "name_of_child"]),
    ({"exam": EXAM, "model": thesis_model()}, ["body"]),
    ({}, ["body"]),
])
def test_a_bad_exam_is_a_422_naming_the_field_and_nothing_is_stored(svc, body, loc):
    client, keys, url, _ = svc
    r = client.post("/patients", json={"id": "bad-exam", **body}, headers=h(keys["a"]))
    assert r.status_code == 422, r.text
    assert [d["loc"][: len(loc)] for d in r.json()["detail"]][0] == loc, r.json()
    assert count(url, Patient, id="bad-exam") == 0 and count(url, PatientVersion, patient_id="bad-exam") == 0


def test_an_update_is_a_new_version_and_the_old_one_is_kept(svc):
    client, keys, url, _ = svc
    a = h(keys["a"])
    client.post("/patients", json={"id": "ver-1", "model": thesis_model()}, headers=a)
    r = client.put("/patients/ver-1", json={"exam": {**EXAM, "body_mass_kg": 31.0}}, headers=a)
    assert r.status_code == 200 and r.json()["version"] == 2 and r.json()["exam"]["body_mass_kg"] == 31.0
    v = client.get("/patients/ver-1/versions", headers=a).json()
    assert [(x["version"], x["source"]) for x in v] == [(1, "model"), (2, "exam")]
    assert v[0]["model"]["segments"]["upper_body"]["mass_kg"] == thesis_model()["segments"]["upper_body"]["mass_kg"]
    assert client.get("/patients/ver-1/versions", headers=h(keys["b"])).status_code == 404


@pytest.mark.parametrize("fmt", ["c3d", "mot", "csv"])
def test_a_measured_gait_is_uploaded_read_and_audited(svc, files, fmt):
    client, keys, url, _ = svc
    pid = f"gait-{fmt}"
    client.post("/patients", json={"id": pid, "exam": EXAM}, headers=h(keys["a"]))
    named = f"Doe_Jane_2026-11-02_walk01.{fmt}"  # a lab's file name may name the child: it is not kept
    r = upload(client, keys["a"], pid, files[fmt], named)
    assert r.status_code == 201, r.text
    g = r.json()
    assert g["summary"]["cycles"] == {"left": 2, "right": 3} and g["format"] == fmt
    assert g["sha256"] == hashlib.sha256(files[fmt].read_bytes()).hexdigest()
    assert g["summary"]["source"].startswith(f"upload {g['sha256'][:12]}: ")
    with session_scope(url) as s:
        row = s.get(MeasuredGaitRow, g["id"])
        stored = json.dumps([row.data, row.summary, *(getattr(row, c.key) for c in row.__table__.columns
                                                      if c.key not in ("data", "summary"))], default=str)
    assert "Doe" not in stored and "Doe" not in r.text
    assert g["summary"]["stance_percent"]["right"] == pytest.approx(60.0, abs=1e-3)
    assert r.headers["Location"] == f"/patients/{pid}/gaits/{g['id']}"
    cyc = client.get(g["links"]["cycles"], headers=h(keys["a"])).json()
    assert len(cyc["percent_of_cycle"]) == len(cyc["curves_deg"]["knee_flexion_left"]) == 51
    assert [x["id"] for x in client.get(f"/patients/{pid}/gaits", headers=h(keys["a"])).json()] == [g["id"]]
    for _ in range(50):  # the audit rows are written in batches
        with session_scope(url) as s:
            seen = [e.resource_ids for e in s.scalars(select(AuditEvent).where(
                AuditEvent.tenant_id == "clinic-a", AuditEvent.route == "/patients/{patient_id}/gaits",
                AuditEvent.action == "create", AuditEvent.status == 201))]
        if {"patient_id": pid} in seen:
            break
        time.sleep(0.1)
    assert {"patient_id": pid} in seen
    # another clinic sees none of it and cannot upload to it
    b = keys["b"]
    assert client.get(f"/patients/{pid}/gaits/{g['id']}", headers=h(b)).status_code == 404
    assert client.get(f"/patients/{pid}/gaits", headers=h(b)).status_code == 404
    assert upload(client, b, pid, files[fmt]).status_code == 404


def test_a_gait_with_gaps_is_stored_and_read_back_on_every_database(svc, files):
    """A gap is NaN in memory and null in the JSON column: Postgres refuses a NaN token."""
    client, keys, url, _ = svc
    client.post("/patients", json={"id": "gap-gait", "exam": EXAM}, headers=h(keys["a"]))
    r = upload(client, keys["a"], "gap-gait", files["gap.c3d"])
    assert r.status_code == 201, r.text
    assert r.json()["summary"]["cycles_with_gaps_left_out"] >= 1
    cyc = client.get(r.json()["links"]["cycles"], headers=h(keys["a"]))
    assert cyc.status_code == 200 and cyc.json()["cycles"]["right"] == 2


def test_a_c3d_upload_while_every_reader_is_busy_is_a_503_and_nothing_is_stored(svc, files, monkeypatch):
    from solver.measured import c3d_file

    client, keys, url, _ = svc
    client.post("/patients", json={"id": "busy-gait", "exam": EXAM}, headers=h(keys["a"]))
    monkeypatch.setattr(c3d_file, "WAIT_S", 0.05)
    held = [c3d_file._CHILDREN.acquire() for _ in range(c3d_file.MAX_CHILDREN)]
    try:
        r = upload(client, keys["a"], "busy-gait", files["c3d"])
    finally:
        for _ in held:
            c3d_file._CHILDREN.release()
    assert r.status_code == 503 and r.headers["Retry-After"] == "5" and "try again" in r.json()["detail"]
    assert count(url, MeasuredGaitRow, patient_id="busy-gait") == 0
    assert upload(client, keys["a"], "busy-gait", files["c3d"]).status_code == 201


def test_a_deleted_gait_leaves_no_bytes_in_the_database_files(svc, files):
    """Uploaded for the wrong child and deleted: on SQLite its row's pages are gone from the
    database file and the WAL (secure_delete and a checkpoint), not only unreachable."""
    client, keys, url, _ = svc
    client.post("/patients", json={"id": "wrong-child", "exam": EXAM}, headers=h(keys["a"]))
    marker = "WRONGCHILDMARKER"
    r = upload(client, keys["a"], "wrong-child", files["csv"], f"{marker}.csv")
    assert r.status_code == 201
    assert client.delete(f"/patients/wrong-child/gaits/{r.json()['id']}", headers=h(keys["a"])).status_code == 204
    assert count(url, MeasuredGaitRow, patient_id="wrong-child") == 0
    if url.startswith("sqlite"):
        db = Path(url.removeprefix("sqlite:///"))
        for f in (db, db.with_name(db.name + "-wal")):
            if f.exists():
                assert marker.encode() not in f.read_bytes(), f


def test_a_stored_gait_that_fails_a_newer_check_does_not_break_the_report(svc, files):
    """Gaits stored before a check (here: an event twice, refused on upload today) still load for
    the report and its ZIP (without the measured overlay) and /cycles is a 409 naming the check."""
    from sqlalchemy.orm.attributes import flag_modified

    client, keys, url, _ = svc
    a = h(keys["a"])
    gid = _calibration(client, keys["a"], "old-gait", files)
    jid = client.post("/jobs", json={"type": "calibrate", "patient_id": "old-gait", "gait_id": gid},
                      headers=a).json()["id"]
    with session_scope(url) as s:
        j, g = s.get(Job, jid), s.get(MeasuredGaitRow, gid)
        for row, d in ((j, j.request["gait"]), (g, g.data)):
            d["events"].append(dict(d["events"][0]) | {"time": d["events"][0]["time"] + 0.02})
            flag_modified(row, "request" if row is j else "data")
    r = client.get(f"/jobs/{jid}/report", headers=a)
    assert r.status_code == 200, r.text
    assert 'id="measured-left-out"' in r.text and "stored before a check it fails" in r.text
    cyc = client.get(f"/patients/old-gait/gaits/{gid}/cycles", headers=a)
    assert cyc.status_code == 409 and "duplicate" in cyc.json()["detail"]


@pytest.mark.parametrize("name, words", [
    ("no-events.c3d", "no events"), ("no-unit.mot", "unit cannot be told"), ("walk.xlsx", "none of"),
])
def test_a_bad_file_is_a_422_saying_what_is_missing_and_nothing_is_stored(svc, files, name, words):
    client, keys, url, _ = svc
    client.post("/patients", json={"id": "bad-gait", "exam": EXAM}, headers=h(keys["a"]))
    path = files.get(name, files["csv"])
    r = upload(client, keys["a"], "bad-gait", path, name)
    assert r.status_code == 422, r.text
    assert words in r.json()["detail"][0]["msg"]
    assert r.json()["detail"][0]["loc"][:2] in (["body", "file"], ["body", "filename"])
    assert count(url, MeasuredGaitRow, patient_id="bad-gait") == 0


def test_an_upload_over_its_limit_is_413(svc):
    client, keys, url, _ = svc
    client.post("/patients", json={"id": "big-gait", "exam": EXAM}, headers=h(keys["a"]))
    r = client.post("/patients/big-gait/gaits", headers=h(keys["a"]),
                    files={"file": ("big.c3d", b"\0" * 500_000, "application/octet-stream")})
    assert r.status_code == 413 and "GAITPLAN_MAX_UPLOAD_BYTES" in r.json()["detail"]
    assert count(url, MeasuredGaitRow, patient_id="big-gait") == 0


def test_an_upload_of_several_megabytes_never_touches_the_disk(tmp_path, files, monkeypatch):
    """Starlette spools a part past 1 MB to an unnamed file in /tmp, whose blocks outlive it: here a
    3 MB recording (a CSV with a long note) is read from memory, and no temporary file is made."""
    import tempfile

    made: list[object] = []
    real = tempfile.TemporaryFile

    def recorded(*a, **kw):
        made.append(a)
        return real(*a, **kw)

    url = f"sqlite:///{tmp_path / 'g.db'}"
    migrate(url)
    app = create_app(Settings(DATABASE_URL=url), enqueue=lambda _: None)
    key = create_key(url, "clinic-a")
    data = files["csv"].read_bytes() + (b"# note " + b"x" * 3000 + b"\n") * 1000
    assert len(data) > 3_000_000
    monkeypatch.setattr(tempfile, "TemporaryFile", recorded)
    with TestClient(app) as client:
        client.post("/patients", json={"id": "big-note", "exam": EXAM}, headers=h(key))
        r = client.post("/patients/big-note/gaits", headers=h(key),
                        files={"file": ("walk.csv", data, "application/octet-stream")})
    assert r.status_code == 201, r.text
    assert made == []


def _calibration(client, key, pid, files):
    client.post("/patients", json={"id": pid, "exam": EXAM}, headers=h(key))
    gid = upload(client, key, pid, files["c3d"]).json()["id"]
    return gid


def test_a_calibrate_job_takes_the_gait_and_the_fit(svc, files):
    client, keys, url, queued = svc
    a = h(keys["a"])
    gid = _calibration(client, keys["a"], "cal-1", files)
    r = client.post("/jobs", json={"type": "calibrate", "patient_id": "cal-1", "gait_id": gid,
                                   "options": {"fit": ["knee_left_lower", "knee_right_lower", "x_end"]}}, headers=a)
    assert r.status_code == 202, r.text
    jid = r.json()["id"]
    assert queued[-1] == jid and r.json()["gait_id"] == gid
    with session_scope(url) as s:
        j = s.get(Job, jid)
        assert j.gait_id == gid and j.request["model"]["parameters"] == ["knee_left_lower", "knee_right_lower", "x_end"]
        assert j.request["patient_parameters"] == ["knee_left_lower", "knee_right_lower"]
        assert j.request["exam"]["gmfcs"] == "II" and len(j.request["gait"]["t"]) > 300
    for body, status, where in (
        ({"type": "calibrate", "patient_id": "cal-1"}, 422, "gait_id"),
        ({"type": "calibrate", "patient_id": "cal-1", "gait_id": "0" * 8}, 404, None),
        ({"type": "calibrate", "patient_id": "cal-1", "gait_id": gid, "options": {"fit": ["knee_left_tau_max"]}},
         422, "options.fit"),
        ({"type": "calibrate", "patient_id": "cal-1", "gait_id": gid, "options": {"fit": ["hip_left_lower"]}},
         422, "options.fit"),
        ({"type": "predict", "patient_id": "cal-1", "gait_id": gid}, 422, "gait_id"),
    ):
        r = client.post("/jobs", json=body, headers=a)
        assert r.status_code == status, (body, r.text)
        if where:
            assert where in str(r.json()["detail"]), r.json()
    other = _calibration(client, keys["a"], "cal-other", files)
    r = client.post("/jobs", json={"type": "calibrate", "patient_id": "cal-1", "gait_id": other}, headers=a)
    assert r.status_code == 404  # another patient's gait


def _calibrate_job(svc, files, patient: str) -> tuple[str, str]:
    """A new patient with a measured gait and its queued calibrate job: (gait id, job id)."""
    client, keys, _, _ = svc
    gid = _calibration(client, keys["a"], patient, files)
    r = client.post("/jobs", json={"type": "calibrate", "patient_id": patient, "gait_id": gid}, headers=h(keys["a"]))
    return gid, r.json()["id"]


def _calibrated(svc, patient: str, jid: str, knee_left_lower: float, fit: dict) -> None:
    """The calibrate job ``jid`` finished as a worker would, its left knee bound fitted to ``knee_left_lower``."""
    client, keys, url, _ = svc
    calibrated = client.get(f"/patients/{patient}", headers=h(keys["a"])).json()["model"]
    calibrated["joints"]["knee_left"]["lower_deg"] = knee_left_lower
    unit = lifecycle.Unit(jid)
    assert isinstance(lifecycle.start(url, unit, lease_s=60), lifecycle.Started)
    assert lifecycle.finish(url, unit, lifecycle.JobState.succeeded,
                            result={"status": "success", "calibrated_patient": calibrated, **fit})


def test_a_calibration_is_saved_as_a_new_version_only_once_it_succeeded(svc, files):
    client, keys, url, _ = svc
    a = h(keys["a"])
    gid, jid = _calibrate_job(svc, files, "cal-2")
    assert client.post("/patients/cal-2/versions", json={"calibration_job_id": jid}, headers=a).status_code == 409
    _calibrated(svc, "cal-2", jid, 21.5, {})
    r = client.post("/patients/cal-2/versions", json={"calibration_job_id": jid}, headers=a)
    assert r.status_code == 201, r.text
    assert r.json()["version"] == 2 and r.json()["p_preop_deg"] == pytest.approx([21.5, 5.0])
    v = client.get("/patients/cal-2/versions", headers=a).json()
    assert v[0]["model"]["joints"]["knee_left"]["lower_deg"] == pytest.approx(15.0)  # the old one kept
    assert v[1]["source"] == f"calibration job {jid} to gait {gid}"
    assert client.post("/patients/cal-2/versions", json={"calibration_job_id": jid},
                       headers=h(keys["b"])).status_code == 404
    pre = client.post("/jobs", json={"type": "preop", "patient_id": "cal-2"}, headers=a).json()["id"]
    r = client.post("/patients/cal-2/versions", json={"calibration_job_id": pre}, headers=a)
    assert r.status_code == 422 and "not calibrate" in r.text


def test_a_calibration_is_never_saved_over_a_model_changed_since_nor_twice(svc, files):
    client, keys, url, _ = svc
    a = h(keys["a"])
    gid, jid = _calibrate_job(svc, files, "cal-old")
    _calibrated(svc, "cal-old", jid, 22.0, {})
    r = client.put("/patients/cal-old", json={"model": thesis_model()}, headers=a)
    assert r.status_code == 200 and r.json().get("exam") is None  # the model given was not built from the exam
    r = client.post("/patients/cal-old/versions", json={"calibration_job_id": jid}, headers=a)
    assert r.status_code == 409 and "has changed since job" in r.text and "version 2" in r.text
    assert client.get("/patients/cal-old", headers=a).json()["version"] == 2  # the change is not undone
    again = client.post("/jobs", json={"type": "calibrate", "patient_id": "cal-old", "gait_id": gid},
                        headers=a).json()["id"]
    _calibrated(svc, "cal-old", again, 23.0, {})
    assert client.post("/patients/cal-old/versions", json={"calibration_job_id": again}, headers=a).status_code == 201
    r = client.post("/patients/cal-old/versions", json={"calibration_job_id": again}, headers=a)
    assert r.status_code == 409 and "already the current model (version 3)" in r.text
    assert len(client.get("/patients/cal-old/versions", headers=a).json()) == 3


def test_a_job_of_an_uncalibrated_patient_draws_its_latest_measured_gait(svc, files):
    """Not fitted, but frozen with the job so the report can set the model beside the child; a patient
    without gaits has none."""
    client, keys, url, _ = svc
    a = h(keys["a"])
    _calibration(client, keys["a"], "shown-1", files)
    second = upload(client, keys["a"], "shown-1", files["mot"]).json()["id"]
    client.post("/patients", json={"id": "shown-none", "exam": EXAM}, headers=a)
    jobs = {pid: client.post("/jobs", json={"type": "preop", "patient_id": pid}, headers=a).json()["id"]
            for pid in ("shown-1", "shown-none")}
    with session_scope(url) as s:
        shown = s.get(Job, jobs["shown-1"]).request["shown_gait"]
        assert shown == s.get(MeasuredGaitRow, second).data
        assert "shown_gait" not in s.get(Job, jobs["shown-none"]).request
        assert "gait" not in s.get(Job, jobs["shown-1"]).request
        assert s.get(Job, jobs["shown-1"]).request["shown_gait_id"] == second
    # a gait deleted (a wrong child's file, say) is no longer drawn in the reports that showed it
    assert client.delete(f"/patients/shown-1/gaits/{second}", headers=a).status_code == 204
    with session_scope(url) as s:
        request = s.get(Job, jobs["shown-1"]).request
        assert "shown_gait" not in request and "shown_gait_id" not in request


def test_a_poor_fit_is_saved_only_when_accepted_and_later_jobs_carry_it(svc, files):
    client, keys, url, _ = svc
    a = h(keys["a"])
    gid, jid = _calibrate_job(svc, files, "cal-poor")
    _calibrated(svc, "cal-poor", jid, 29.0, {"poor_fit": True, "poor_fit_threshold_deg": 5.0,
                                             "rms_deg": {"hip_left": 3.0, "knee_left": 16.4}})
    r = client.post("/patients/cal-poor/versions", json={"calibration_job_id": jid}, headers=a)
    assert r.status_code == 409 and "knee left 16.4° RMS (limit 5°)" in r.text and "accept_poor_fit" in r.text
    assert client.get("/patients/cal-poor", headers=a).json()["version"] == 1  # nothing saved
    r = client.post("/patients/cal-poor/versions", json={"calibration_job_id": jid, "accept_poor_fit": True},
                    headers=a)
    assert r.status_code == 201, r.text
    pre = client.post("/jobs", json={"type": "preop", "patient_id": "cal-poor"}, headers=a).json()["id"]
    with session_scope(url) as s:
        cal = s.get(Job, pre).request["calibrated_to"]
        assert "shown_gait" not in s.get(Job, pre).request  # the calibration's gait is the one drawn
    assert cal["poor_fit"] is True and cal["poor_fit_threshold_deg"] == 5.0 and cal["rms_deg"]["knee_left"] == 16.4
    assert cal["poor_fit_because"] == ["knee left 16.4° RMS (limit 5°)"]


def test_erasing_the_patient_erases_its_exam_gaits_and_versions(svc, files):
    client, keys, url, _ = svc
    a = h(keys["a"])
    gid = _calibration(client, keys["a"], "cal-3", files)
    jid = client.post("/jobs", json={"type": "calibrate", "patient_id": "cal-3", "gait_id": gid},
                      headers=a).json()["id"]
    assert client.delete("/patients/cal-3", headers=a).status_code == 409  # its job is queued
    client.delete(f"/jobs/{jid}", headers=a)
    assert client.delete("/patients/cal-3", headers=a).status_code == 204
    assert client.get(f"/patients/cal-3/gaits/{gid}", headers=a).status_code == 404
    for table, key in ((MeasuredGaitRow, "patient_id"), (PatientVersion, "patient_id"), (Job, "patient_id"),
                       (Patient, "id")):
        assert count(url, table, **{key: "cal-3"}) == 0, table
    assert count(url, MeasuredGaitRow, patient_id="cal-1") == 1  # another patient's gait stays


def test_every_time_an_answer_carries_is_utc_with_its_offset(svc, files):
    """SQLite gives its timestamps back without their offset: they read as UTC there as on Postgres."""
    client, keys, _, _ = svc
    a = h(keys["a"])
    gid = _calibration(client, keys["a"], "utc-1", files)
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "utc-1"}, headers=a).json()["id"]
    times = [client.get("/patients/utc-1", headers=a).json()["created_at"],
             client.get("/patients/utc-1/versions", headers=a).json()[0]["created_at"],
             client.get(f"/patients/utc-1/gaits/{gid}", headers=a).json()["created_at"],
             client.get(f"/jobs/{jid}", headers=a).json()["created_at"]]
    assert all(t.endswith("Z") for t in times), times
