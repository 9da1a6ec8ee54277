"""The HTTP API on SQLite and on Postgres: every endpoint, auth and tenancy, validation, idempotency.

The queue is replaced by a list of job ids here (these tests do not claim to test the worker;
tests/test_service_worker.py runs a real Celery worker on real Redis).
"""

from __future__ import annotations

import asyncio

import anyio.to_thread
import httpx
import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.storage import create_key

from .service_helpers import fresh_database, intervention, thesis_model


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)], scope="module")
def service(request, tmp_path_factory):
    url = fresh_database(request.param, tmp_path_factory)
    queued: list[str] = []
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("data"), DATABASE_URL=url), enqueue=queued.append)
    keys = {t: create_key(url, t) for t in ("clinic-a", "clinic-b")}
    with TestClient(app) as client:
        yield client, keys, queued


def h(key: str, **extra: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}", **extra}


def make_patient(client, key, pid="p-001", model=None):
    return client.post("/patients", json={"id": pid, "model": model or thesis_model()}, headers=h(key))


def test_health_and_docs(service):
    client, _, _ = service
    assert client.get("/health").json() == {"status": "ok"}
    assert client.get("/docs").status_code == 200
    schema = client.get("/openapi.json").json()
    paths = schema["paths"]
    assert {"/patients", "/jobs", "/jobs/{job_id}", "/jobs/{job_id}/result"} <= set(paths)
    # A result's schema is declared, by job type: an analysis carries its method, solves and sensitivities.
    result = paths["/jobs/{job_id}/result"]["get"]["responses"]["200"]["content"]["application/json"]["schema"]
    assert {"$ref": "#/components/schemas/AnalysisResult"} in result["anyOf"]
    analysis = schema["components"]["schemas"]["AnalysisResult"]["properties"]
    assert {"method", "lower_level_solves", "lower_level_failures", "sensitivity",
            "sensitivity_errors"} <= set(analysis)
    assert all(analysis[k].get("description") for k in ("method", "lower_level_solves", "sensitivity"))
    sens = schema["components"]["schemas"]["SensitivitySummary"]["properties"]
    assert {"phi", "per_unit", "p_deg"} <= set(sens) and all(v.get("description") for v in sens.values())
    # the method is the upper levels' enumeration, declared once (solver.summaries.UpperLevel)
    from solver.summaries import UpperLevel

    methods = schema["components"]["schemas"]["UpperLevel"]["enum"]
    assert methods == [m.value for m in UpperLevel]


def test_patient_crud(service):
    client, keys, _ = service
    k = keys["clinic-a"]
    r = make_patient(client, k, "crud-1")
    assert r.status_code == 201 and r.headers["location"] == "/patients/crud-1"
    assert r.json()["p_preop_deg"] == pytest.approx([20.0, 20.0])
    assert make_patient(client, k, "crud-1").status_code == 409
    assert "crud-1" in [p["id"] for p in client.get("/patients", headers=h(k)).json()]
    m = thesis_model()
    m["joints"]["knee_left"]["lower_deg"] = 25.0
    r = client.put("/patients/crud-1", json={"model": m}, headers=h(k))
    assert r.status_code == 200 and r.json()["p_preop_deg"] == pytest.approx([25.0, 20.0])
    assert client.get("/patients/crud-1", headers=h(k)).json()["model"]["joints"]["knee_left"]["lower_deg"] == 25.0
    assert client.delete("/patients/crud-1", headers=h(k)).status_code == 204
    assert client.get("/patients/crud-1", headers=h(k)).status_code == 404


def test_no_field_for_names_or_birth_dates(service):
    client, keys, _ = service
    r = client.post("/patients", json={"id": "x1", "name": "Jane Doe", "model": thesis_model()},
                    headers=h(keys["clinic-a"]))
    assert r.status_code == 422
    m = thesis_model() | {"birth_date": "2015-01-01"}
    assert make_patient(client, keys["clinic-a"], "x2", m).status_code == 422
    assert client.post("/patients", json={"id": "Jane Doe", "model": thesis_model()},
                       headers=h(keys["clinic-a"])).status_code == 422


def _bad(path, value):
    m = thesis_model()
    node = m
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return m


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("segments", "thigh_left", "mass_kg"), -1.0, "mass_kg"),
        (("segments", "shank_right", "mass_kg"), 0.0, "mass_kg"),
        (("joints", "knee_left", "lower_deg"), 130.0, "lower_deg"),
        (("gait", "friction_coefficient"), -0.1, "friction_coefficient"),
        (("parameters",), ["hip_left_lower"], "parameters"),
        (("parameters",), ["elbow_lower"], "parameters"),
    ],
)
def test_bad_models_are_422_naming_the_field(service, path, value, field):
    client, keys, _ = service
    r = make_patient(client, keys["clinic-a"], "bad", _bad(path, value))
    assert r.status_code == 422, r.text
    assert any(field in (".".join(map(str, d["loc"])) + d["msg"]) for d in r.json()["detail"]), r.json()


def test_nan_is_rejected(service):
    client, keys, _ = service
    body = '{"id": "nan1", "model": ' + __import__("json").dumps(thesis_model()).replace(
        '"mass_kg": 44.61', '"mass_kg": NaN') + "}"
    r = client.post("/patients", content=body, headers=h(keys["clinic-a"], **{"Content-Type": "application/json"}))
    assert r.status_code == 422


@pytest.mark.parametrize(
    ("body", "field"),
    [
        (intervention(box=((10.0, 0.0), (0.0, 10.0))), "box_deg"),
        (intervention(p=(12.0, 5.0)), "p_nominal_deg"),
        (intervention(box=((0.0, 10.0), (0.0, 200.0))), "box_deg"),
        (intervention(assessment="happiness"), "assessment"),
        (intervention(box=((0.0, 10.0),)), "box_deg"),
        ({**intervention(), "parameters": ["knee_left_lower"]}, "box_deg"),
    ],
)
def test_bad_interventions_are_422_naming_the_field(service, body, field):
    client, keys, _ = service
    k = keys["clinic-a"]
    make_patient(client, k, "iv-bad")
    r = client.post("/patients/iv-bad/interventions", json=body, headers=h(k))
    assert r.status_code == 422, r.text
    assert any(field in ".".join(map(str, d["loc"])) for d in r.json()["detail"]), r.json()
    if body.get("box_deg") == [[10.0, 0.0], [0.0, 10.0]]:
        # in the unit the user wrote, not the solver's radians, at the interval's place
        assert "lower bound 10° above upper bound 0°" in r.text, r.text
        assert [d["loc"] for d in r.json()["detail"]] == [["body", "box_deg", 0]]


def test_a_repeated_parameter_is_a_422_at_parameters(service):
    client, keys, _ = service
    k = keys["clinic-a"]
    make_patient(client, k, "iv-dup")
    body = {"parameters": ["knee_left_lower", "knee_left_lower"], "p_nominal": [5, 5], "box": [[2, 9], [2, 9]]}
    r = client.post("/patients/iv-dup/interventions", json=body, headers=h(k))
    assert r.status_code == 422 and [d["loc"][:2] for d in r.json()["detail"]] == [["body", "parameters"]], r.text
    assert client.get("/patients/iv-dup/interventions", headers=h(k)).json() == []


def test_interventions_and_jobs(service):
    client, keys, queued = service
    k = keys["clinic-a"]
    make_patient(client, k, "job-1")
    iv = client.post("/patients/job-1/interventions", json=intervention(), headers=h(k))
    assert iv.status_code == 201
    iid = iv.json()["id"]
    assert client.get(f"/patients/job-1/interventions/{iid}", headers=h(k)).json()["box_deg"] == [[0, 10], [0, 10]]
    assert len(client.get("/patients/job-1/interventions", headers=h(k)).json()) == 1
    r = client.post("/jobs", json={"type": "worst_case", "patient_id": "job-1", "intervention_id": iid},
                    headers=h(k))
    assert r.status_code == 202 and r.headers["location"] == f"/jobs/{r.json()['id']}"
    job = r.json()
    assert job["state"] == "queued" and queued[-1] == job["id"]
    assert client.get(f"/jobs/{job['id']}", headers=h(k)).json()["state"] == "queued"
    assert job["id"] in [j["id"] for j in client.get("/jobs", headers=h(k)).json()]
    assert client.get(f"/jobs/{job['id']}/result", headers=h(k)).status_code == 409
    # A worst case needs an intervention.
    r = client.post("/jobs", json={"type": "worst_case", "patient_id": "job-1"}, headers=h(k))
    assert r.status_code == 422 and "intervention_id" in r.text
    assert client.post("/jobs", json={"type": "levitate", "patient_id": "job-1"}, headers=h(k)).status_code == 422
    # The upper level's method: one of the solver's, named in the error; nothing is stored for a bad one.
    n_jobs = len(client.get("/jobs", headers=h(k)).json())
    r = client.post("/jobs", json={"type": "worst_case", "patient_id": "job-1", "intervention_id": iid,
                                   "options": {"method": "newton"}}, headers=h(k))
    assert r.status_code == 422 and "method" in r.text and "gradient" in r.text
    assert len(client.get("/jobs", headers=h(k)).json()) == n_jobs
    r = client.post("/jobs", json={"type": "best_treatment", "patient_id": "job-1", "intervention_id": iid,
                                   "options": {"method": "bobyqa"}}, headers=h(k))
    assert r.status_code == 202
    # …and the classical approach's Training Approach takes it too.
    r = client.post("/jobs", json={"type": "classical", "patient_id": "job-1", "intervention_id": iid,
                                   "options": {"method": "newton"}}, headers=h(k))
    assert r.status_code == 422 and "method" in r.text
    r = client.post("/jobs", json={"type": "classical", "patient_id": "job-1", "intervention_id": iid,
                                   "options": {"method": "gradient"}}, headers=h(k))
    assert r.status_code == 202
    # Cancelling a queued job cancels it at once; deleting a patient with an active job is refused.
    r2 = client.post("/jobs", json={"type": "preop", "patient_id": "job-1"}, headers=h(k)).json()
    assert client.delete("/patients/job-1", headers=h(k)).status_code == 409
    assert client.delete(f"/jobs/{r2['id']}", headers=h(k)).json()["state"] == "cancelled"
    assert client.delete(f"/jobs/{job['id']}", headers=h(k)).json()["state"] == "cancelled"
    assert client.delete(f"/patients/job-1/interventions/{iid}", headers=h(k)).status_code == 204


def test_an_intervention_on_any_registry_parameter_in_its_units(service):
    """Strength and segment length in N·m and m, stored with their units; the solver's values
    are SI; a job on it is queued. Unknown names and values outside the registry's range are
    422s naming the field, and nothing is stored."""
    from solver.model.intervention import Intervention

    client, keys, _ = service
    k = keys["clinic-a"]
    make_patient(client, k, "iv-units")
    body = {"parameters": ["knee_left_tau_max", "thigh_left_length"], "p_nominal": [80.0, 0.42],
            "box": [[60.0, 100.0], [0.40, 0.44]]}
    r = client.post("/patients/iv-units/interventions", json=body, headers=h(k))
    assert r.status_code == 201, r.text
    out = r.json()
    assert out["units"] == ["N·m", "m"] and out["p_nominal"] == [80.0, 0.42] and out["box_deg"] is None
    assert Intervention.from_spec(out).box_internal().upper == (100.0, 0.44)
    job = client.post("/jobs", json={"type": "worst_case", "patient_id": "iv-units", "intervention_id": out["id"]},
                      headers=h(k))
    assert job.status_code == 202, job.text
    bad = [
        ({**body, "parameters": ["knee_left_strength", "thigh_left_length"]}, ("parameters",), "choose from"),
        ({**body, "p_nominal": [5000.0, 0.42], "box": [[60.0, 6000.0], [0.40, 0.44]]}, ("box",), "1000"),
        ({**body, "box_deg": body["box"], "p_nominal_deg": body["p_nominal"], "box": None, "p_nominal": None},
         ("box_deg",), "not an angle"),
        ({**body, "box": [[60.0, 100.0]]}, ("box",), "expected 2 intervals"),
        ({**body, "p_nominal_deg": [5.0, 5.0]}, ("p_nominal_deg",), "not both"),
    ]
    for b, loc, words in bad:
        r = client.post("/patients/iv-units/interventions", json=b, headers=h(k))
        assert r.status_code == 422, (b, r.text)
        detail = r.json()["detail"][0]
        assert tuple(detail["loc"][1:1 + len(loc)]) == loc and words in detail["msg"], detail
    assert len(client.get("/patients/iv-units/interventions", headers=h(k)).json()) == 1


def test_idempotency_key(service):
    client, keys, queued = service
    k = keys["clinic-a"]
    make_patient(client, k, "idem")
    body = {"type": "preop", "patient_id": "idem"}
    a = client.post("/jobs", json=body, headers=h(k, **{"Idempotency-Key": "abc-1"}))
    b = client.post("/jobs", json=body, headers=h(k, **{"Idempotency-Key": "abc-1"}))
    assert a.status_code == b.status_code == 202 and a.json()["id"] == b.json()["id"]
    assert queued.count(a.json()["id"]) == 1
    c = client.post("/jobs", json={**body, "patient_id": "idem-2"}, headers=h(k, **{"Idempotency-Key": "abc-1"}))
    assert c.status_code == 422 and "Idempotency-Key" in c.text
    # The same key in another clinic is another job.
    make_patient(client, keys["clinic-b"], "idem")
    d = client.post("/jobs", json=body, headers=h(keys["clinic-b"], **{"Idempotency-Key": "abc-1"}))
    assert d.status_code == 202 and d.json()["id"] != a.json()["id"]


def test_many_concurrent_requests_never_wait_for_a_connection(tmp_path_factory):
    """More requests in flight than the pool has connections, and one API thread: a request holds
    its connection while it waits for the thread (dependency teardown runs there), so a bounded pool
    deadlocked here until its 30 s timeout and answered 500."""
    url = fresh_database("sqlite", tmp_path_factory)
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("data"), DATABASE_URL=url), enqueue=lambda _: None)
    key = create_key(url, "clinic-a")

    async def burst() -> list[int]:
        anyio.to_thread.current_default_thread_limiter().total_tokens = 1
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://api") as c:
            rs = await asyncio.gather(*(c.get("/patients", headers=h(key)) for _ in range(40)))
        return [r.status_code for r in rs]

    codes = asyncio.run(asyncio.wait_for(burst(), 20))
    assert codes == [200] * 40
