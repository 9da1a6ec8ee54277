"""Security and abuse, on SQLite and on Postgres: keys on every route, tenant isolation of every
resource and of the solution cache, hashed keys, revocation at once, the audit log, CORS, body
limits, hostile input, and the per-tenant limits."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from service.app import create_app
from service.models import Tenant
from service.settings import Settings
from service.storage import cached_solutions, create_key, session_scope, solution_at, store_solution
from solver.ocp.solution import GaitSolution, PhaseTrajectory

from .service_helpers import fresh_database, intervention, reset_postgres, thesis_model

OPEN = {"/health", "/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc"}


def tiny_solution(p: list[float], family: str = "fam-1") -> GaitSolution:
    """A stored-solution row's payload (two phases of two nodes): what the cache keeps."""
    ph = [PhaseTrajectory(t=[0.0, 0.4 * (k + 1)], x=[[0.0] * 14] * 2, u=[[0.0] * 4] * 2,
                          ground_reaction=[[0.0, 300.0]] * 2, passive=[[0.0] * 4] * 2, stance=s)
          for k, s in enumerate(("right", "left"))]
    return GaitSolution(status="success", reason="Solve_Succeeded", p=p, parameters=["knee_left_lower"],
                        bounds=[0.0] * 8, objective=0.3, T1=0.4, T2=0.8, effort=0.2, iterations=5, wall_s=0.1,
                        max_constraint_violation=1e-9, phases=ph, x_end_plus=[0.0] * 14, n_intervals=1,
                        family=family)


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)], scope="module")
def svc(request, tmp_path_factory):
    url = fresh_database(request.param, tmp_path_factory)
    queued: list[str] = []
    settings = Settings(DATABASE_URL=url, max_active_jobs=3, max_sweep_points=25, max_starts=4,
                        max_auth_failures=10_000)
    app = create_app(settings, enqueue=queued.append)
    keys = {"a": create_key(url, "clinic-a"), "b": create_key(url, "clinic-b"),
            "a-admin": create_key(url, "clinic-a", admin=True), "b-admin": create_key(url, "clinic-b", admin=True)}
    with TestClient(app) as client:
        yield client, keys, url, app
    if request.param == "postgres":
        reset_postgres(url)


def h(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def fill(path: str) -> str:
    return (path.replace("{patient_id}", "p-1").replace("{job_id}", "00000000-0000-0000-0000-000000000000")
            .replace("{intervention_id}", "00000000-0000-0000-0000-000000000000").replace("{solution_id}", "1")
            .replace("{key_id}", "1"))


def test_every_route_but_health_and_docs_needs_a_key(svc):
    client, _, _, _ = svc
    routes = [(m.upper(), path) for path, ops in client.get("/openapi.json").json()["paths"].items() for m in ops]
    checked = 0
    for method, path in routes:
        if path in OPEN:
            continue
        for headers in ({}, h("gp_not-a-key")):
            r = client.request(method, fill(path), headers=headers, json={})
            assert r.status_code == 401, (method, path, r.status_code, r.text)
            assert r.json()["detail"] and r.headers["www-authenticate"] == "Bearer"
        checked += 1
    assert checked >= 25


def test_another_tenants_data_is_404_everywhere(svc):
    client, keys, url, _ = svc
    a, b = h(keys["a"]), h(keys["b"])
    assert client.post("/patients", json={"id": "iso-1", "model": thesis_model()}, headers=a).status_code == 201
    iid = client.post("/patients/iso-1/interventions", json=intervention(), headers=a).json()["id"]
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "iso-1"}, headers=a).json()["id"]
    with session_scope(url) as s:
        sid = store_solution(s, "clinic-a", "iso-1", tiny_solution([0.1]))
    for method, path in [
        ("get", "/patients/iso-1"), ("put", "/patients/iso-1"), ("delete", "/patients/iso-1"),
        ("get", "/patients/iso-1/interventions"), ("post", "/patients/iso-1/interventions"),
        ("get", f"/patients/iso-1/interventions/{iid}"), ("delete", f"/patients/iso-1/interventions/{iid}"),
        ("get", f"/jobs/{jid}"), ("delete", f"/jobs/{jid}"), ("get", f"/jobs/{jid}/result"),
        ("get", f"/jobs/{jid}/solutions"), ("get", f"/jobs/{jid}/report"), ("post", f"/jobs/{jid}/report-link"),
        ("get", f"/jobs/{jid}/export.zip"), ("get", f"/solutions/{sid}"), ("get", f"/solutions/{sid}.csv"),
        ("get", f"/solutions/{sid}/export.mot"), ("get", f"/solutions/{sid}/model.bioMod"),
    ]:
        body = {"model": thesis_model()} if method == "put" else intervention() if method == "post" else None
        r = client.request(method, path, headers=b, json=body)
        assert r.status_code == 404, (method, path, r.status_code, r.text)
        assert "clinic-a" not in r.text
    assert client.get(f"/solutions/{sid}", headers=a).status_code == 200
    assert client.get(f"/jobs/{jid}", headers=a).status_code == 200
    assert "iso-1" not in [p["id"] for p in client.get("/patients", headers=b).json()]
    assert jid not in [j["id"] for j in client.get("/jobs", headers=b).json()]
    # The job of clinic b at the same patient id cannot reach clinic a's patient either.
    r = client.post("/jobs", json={"type": "predict", "patient_id": "iso-1", "intervention_id": iid}, headers=b)
    assert r.status_code == 404
    # The solution cache is per tenant: the same family and p is another row for b, never a's.
    with session_scope(url) as s:
        assert cached_solutions(s, "clinic-b", "fam-1") == []
        assert solution_at(s, "clinic-b", "fam-1", [0.1]) is None
        assert len(cached_solutions(s, "clinic-a", "fam-1")) == 1
        assert store_solution(s, "clinic-b", "iso-1", tiny_solution([0.1])) != sid


def test_an_answer_replaces_another_gait_stored_at_its_p(svc):
    """One gait per p in the cache: a solve along the way keeps the first stored; an analysis's
    answer (``replace``) replaces a different gait at its p, so its row holds the answer's gait."""
    import dataclasses

    _, keys, url, _ = svc
    first = tiny_solution([0.2])
    other = dataclasses.replace(first, objective=0.31)
    with session_scope(url) as s:
        sid = store_solution(s, "clinic-a", "ans-1", first)
        assert store_solution(s, "clinic-a", "ans-1", other) == sid
        assert solution_at(s, "clinic-a", "fam-1", [0.2]).objective == pytest.approx(0.3)
        assert store_solution(s, "clinic-a", "ans-1", other, replace=True) == sid
        assert solution_at(s, "clinic-a", "fam-1", [0.2]).objective == pytest.approx(0.31)


def test_keys_are_stored_hashed(svc):
    _, keys, url, _ = svc
    eng = create_engine(url)
    with eng.connect() as c:
        dump = json.dumps([list(map(str, r)) for r in c.execute(text("SELECT * FROM api_keys"))])
    eng.dispose()
    for k in keys.values():
        assert k not in dump and k[:10] in dump  # the prefix is kept to tell keys apart, never the key


def test_a_revoked_key_stops_working_at_once(svc):
    client, keys, _, _ = svc
    admin = h(keys["a-admin"])
    new = client.post("/keys", json={}, headers=admin).json()["key"]
    assert client.get("/patients", headers=h(new)).status_code == 200
    kid = next(k["id"] for k in client.get("/keys", headers=admin).json() if new.startswith(k["prefix"]))
    assert client.post("/keys", json={}, headers=h(new)).status_code == 403  # not an admin key
    assert client.delete(f"/keys/{kid}", headers=h(keys["b-admin"])).status_code == 404  # not b's key
    assert client.delete(f"/keys/{kid}", headers=admin).json() == {"id": kid, "revoked": True}
    r = client.get("/patients", headers=h(new))
    assert r.status_code == 401 and "revoked" in r.json()["detail"]
    listed = client.get("/keys", headers=admin).json()
    assert all(new not in json.dumps(listed) for _ in [0]) and any(k["id"] == kid and k["revoked"] for k in listed)


def test_the_audit_log_says_who_did_what_when(svc):
    client, keys, _, _ = svc
    a, admin = h(keys["a"]), h(keys["a-admin"])
    assert client.post("/patients", json={"id": "aud-1", "model": thesis_model()}, headers=a).status_code == 201
    client.get("/patients/aud-1", headers=a)
    client.put("/patients/aud-1", json={"model": thesis_model()}, headers=a)
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "aud-1"}, headers=a).json()["id"]
    client.get(f"/jobs/{jid}", headers=a)
    client.delete(f"/jobs/{jid}", headers=a)
    client.delete("/patients/aud-1", headers=a)
    client.get("/patients/aud-1", headers=h(keys["b"]))  # b's attempt is b's event, not a's
    assert client.get("/audit", headers=a).status_code == 403
    events = client.get("/audit", params={"limit": 50}, headers=admin).json()
    mine = [(e["action"], e["route"], e["status"]) for e in reversed(events)
            if e["resource_ids"].get("patient_id") == "aud-1" or e["resource_ids"].get("job_id") == jid
            or (e["route"] in ("/patients", "/jobs") and e["action"] == "create")]
    for want in [("read", "/patients/{patient_id}", 200), ("update", "/patients/{patient_id}", 200),
                 ("create", "/jobs", 202), ("read", "/jobs/{job_id}", 200), ("delete", "/jobs/{job_id}", 202),
                 ("delete", "/patients/{patient_id}", 204), ("create", "/patients", 201)]:
        assert want in mine, (want, mine)
    key_ids = {e["key_id"] for e in events}
    assert len(key_ids) >= 1 and 0 not in key_ids and all(e["at"] for e in events)
    b_events = client.get("/audit", headers=h(keys["b-admin"])).json()
    assert all("aud-1" != e["resource_ids"].get("patient_id") or e["status"] == 404 for e in b_events)
    # `since` with an offset is the same instant on every database (SQLite compares stored text)
    import datetime as dt

    t = dt.datetime.now(dt.UTC) - dt.timedelta(hours=1)
    utc = client.get("/audit", params={"since": t.isoformat(), "limit": 1000}, headers=admin).json()
    east = client.get("/audit", params={"since": t.astimezone(dt.timezone(dt.timedelta(hours=5))).isoformat(),
                                        "limit": 1000}, headers=admin).json()
    assert utc and {e["at"] for e in utc} <= {e["at"] for e in east}
    assert not any(e["resource_ids"].get("job_id") == jid for e in b_events)


def test_the_audit_keeps_no_text_a_client_typed_where_an_id_belongs(svc):
    """A name typed into the path is refused (422, 404) and is neither in the audit log nor in
    auth_failures: only ids that could be ids, and route templates."""
    from sqlalchemy import select

    from service.models import AuthFailure

    client, keys, url, _ = svc
    a, admin = h(keys["a"]), h(keys["a-admin"])
    name = "Erika Musterfrau geb. 01.02.2015"
    assert client.get(f"/patients/{name}", headers=a).status_code == 422
    assert client.get(f"/{name.replace(' ', '-')}", headers=a).status_code == 404
    assert client.get(f"/patients/{name}", headers={"Authorization": "Bearer gp_" + "y" * 43}).status_code == 401
    events = client.get("/audit", params={"limit": 50}, headers=admin).json()
    assert "Musterfrau" not in json.dumps(events)
    assert any(e["resource_ids"].get("patient_id") == "(not an id; not kept)" for e in events)
    assert any(e["route"] == "(no such route)" and e["status"] == 404 for e in events)
    with session_scope(url) as s:
        paths = [f.path for f in s.scalars(select(AuthFailure))]
    assert paths and not any("Musterfrau" in p for p in paths) and "/patients/(not kept)" in paths


def test_cors_is_closed_by_default(svc):
    client, _, url, _ = svc
    pre = {"Origin": "https://evil.example", "Access-Control-Request-Method": "GET"}
    r = client.options("/patients", headers=pre)
    assert "access-control-allow-origin" not in r.headers
    assert "access-control-allow-origin" not in client.get("/health", headers={"Origin": "https://evil.example"}).headers
    opened = TestClient(create_app(Settings(DATABASE_URL=url, cors_origins=["https://lab.example"]),
                                   enqueue=lambda j: None))
    r = opened.options("/patients", headers={**pre, "Origin": "https://lab.example"})
    assert r.headers["access-control-allow-origin"] == "https://lab.example"


def test_hostile_input_is_rejected_cleanly(svc):
    client, keys, _, _ = svc
    a = {**h(keys["a"]), "content-type": "application/json"}
    cases = {
        "deep": ("[" * 50_000 + "]" * 50_000, 400, "nested too deeply"),
        "big": (json.dumps({"id": "big-1", "model": thesis_model(), "x": "y" * 2_000_000}), 413, "limit"),
        "nan": (json.dumps({"id": "n-1", "model": {**thesis_model(), "hip_offset_m": float("nan")}}), 422,
                "hip_offset_m"),
        "inf": (json.dumps({"id": "n-1", "model": {**thesis_model(), "hip_offset_m": float("-inf")}}), 422,
                "hip_offset_m"),
        "unicode": (json.dumps({"id": "pätiënt-ü", "model": thesis_model()}), 422, "id"),
        "sql": (json.dumps({"id": "x'; DROP TABLE patients;--", "model": thesis_model()}), 422, "id"),
        "huge-array": (json.dumps({"id": "arr-1",
                                   "model": {**thesis_model(), "parameters": ["knee_left_lower"] * 50_000}}),
                       422, "parameters"),
    }
    for name, (body, status, words) in cases.items():
        r = client.post("/patients", content=body, headers=a)
        assert r.status_code == status, (name, r.status_code, r.text[:300])
        assert words in r.text and len(r.content) < 20_000, (name, r.text[:300])
        assert "NaN" not in r.text and "Infinity" not in r.text
    assert client.get("/patients/x'%3B DROP TABLE patients", headers=a).status_code == 422
    assert client.get("/patients", headers=h(keys["a"])).status_code == 200  # the table is still there
    r = client.post("/patients", content=b'{"id": "chunked-1", "model": ' + b" " * 1_500_000 + b"{}}",
                    headers={**a, "content-length": "abc"})
    assert r.status_code == 413


def test_the_limits_per_tenant(svc):
    client, keys, url, _ = svc
    a = h(keys["a"])
    client.post("/patients", json={"id": "lim-1", "model": thesis_model()}, headers=a)
    iid = client.post("/patients/lim-1/interventions", json=intervention(), headers=a).json()["id"]
    base = {"patient_id": "lim-1", "intervention_id": iid}
    r = client.post("/jobs", json={**base, "type": "sweep", "options": {"points_per_axis": 6}}, headers=a)
    assert r.status_code == 422 and "max_sweep_points = 25" in r.text
    assert r.json()["detail"][0]["loc"] == ["body", "options", "points_per_axis"]
    r = client.post("/jobs", json={**base, "type": "worst_case", "options": {"starts": "grid:3"}}, headers=a)
    assert r.status_code == 422 and "max_starts = 4" in r.text
    r = client.post("/jobs", json={**base, "type": "worst_case", "options": {"starts": 7}}, headers=a)
    assert r.status_code == 422 and "6 points to start from" in r.text  # a box of 2 parameters, whatever the limit
    for bad in ("grid:x", "grid:1", "grid:0", "²", "0", 0, -1, "grid:²", "x" * 1000, 1.5, True, 7, "1000"):
        r = client.post("/jobs", json={**base, "type": "worst_case", "options": {"starts": bad}}, headers=a)
        assert r.status_code == 422, (bad, r.text)
        assert [d["loc"][:3] for d in r.json()["detail"]] == [["body", "options", "starts"]] * len(r.json()["detail"])
        assert "invalid literal" not in r.text and len(r.text) < 2000
    for k in ("a-admin", "a"):  # any key of the tenant reads its limits
        assert client.get("/limits", headers=h(keys[k])).json() == {
            "max_active_jobs": 3, "max_sweep_points": 25, "max_starts": 4}
    for j in client.get("/jobs", params={"state": "queued"}, headers=a).json():
        client.delete(f"/jobs/{j['id']}", headers=a)
    ok = [client.post("/jobs", json={**base, "type": "sweep", "options": {"points_per_axis": 5}}, headers=a)
          for _ in range(3)]
    assert all(r.status_code == 202 for r in ok)
    r = client.post("/jobs", json={**base, "type": "predict"}, headers=a)
    assert r.status_code == 429 and "max_active_jobs = 3" in r.json()["detail"] and r.headers["retry-after"]
    assert client.post("/jobs", json={"type": "preop", "patient_id": "lim-1"}, headers=h(keys["b"])).status_code == 404
    with session_scope(url) as s:  # a clinic's own limits override the service's
        s.get(Tenant, "clinic-a").limits = {"max_active_jobs": 4}
    assert client.post("/jobs", json={**base, "type": "predict"}, headers=a).status_code == 202
    for r in ok:
        client.delete(f"/jobs/{r.json()['id']}", headers=a)


def test_the_migrations_build_exactly_the_models(svc):
    """Alembic's head and service.models agree (a column added to one only would show here)."""
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from service.models import Base

    _, _, url, _ = svc
    eng = create_engine(url)
    with eng.connect() as c:
        assert compare_metadata(MigrationContext.configure(c), Base.metadata) == []
    eng.dispose()


def test_no_secret_has_a_default_outside_the_embedded_mode():
    """docker-compose.yml takes every secret from the environment and refuses to start without it."""
    import re
    from pathlib import Path

    import yaml

    text_ = (Path(__file__).parents[1] / "docker-compose.yml").read_text()
    doc = yaml.safe_load(text_)
    env = {**doc["x-gaitplan"]["environment"], **doc["services"]["postgres"]["environment"]}
    assert env["POSTGRES_PASSWORD"] == "${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}"
    assert env["GAITPLAN_REPORT_LINK_SECRET"].startswith("${GAITPLAN_REPORT_LINK_SECRET:?")
    assert "${POSTGRES_PASSWORD:?" in env["DATABASE_URL"] and not re.search(r"gaitplan:gaitplan@", text_)
    assert Settings().report_link_secret is None and Settings().cors_origins == []


def test_results_never_contain_nan(svc):
    """A solver answer with NaN or ±∞ (say, a failed point's objective) is stored and served as null."""
    from service import lifecycle

    client, keys, url, _ = svc
    a = h(keys["a"])
    client.post("/patients", json={"id": "nan-1", "model": thesis_model()}, headers=a)
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "nan-1"}, headers=a).json()["id"]
    unit = lifecycle.Unit(jid)
    assert isinstance(lifecycle.start(url, unit, lease_s=60), lifecycle.Started)  # as a worker does
    assert lifecycle.finish(url, unit, lifecycle.JobState.succeeded,
                            result={"status": "success", "objective": float("nan"),
                                    "points": [{"value": float("inf")}, {"value": -float("inf")}]},
                            message={"message": "done", "value": float("nan")})
    r = client.get(f"/jobs/{jid}/result", headers=a)
    body = json.loads(r.text, parse_constant=lambda c: pytest.fail(f"{c} in the result"))
    assert body == {"status": "success", "objective": None, "points": [{"value": None}, {"value": None}]}
    job = json.loads(client.get(f"/jobs/{jid}", headers=a).text, parse_constant=lambda c: pytest.fail(c))
    assert job["progress"]["value"] is None
    tiny = tiny_solution([0.2])
    tiny.objective = float("nan")
    assert "NaN" not in tiny.to_json() and json.loads(tiny.to_json())["objective"] is None
