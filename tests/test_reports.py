"""Reports and exports of real finished jobs of every type (real IPOPT solves, run in-process by
the worker's own ``run_job`` on SQLite), and the report in a real browser (headless Chromium)."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import re
import shutil
import zipfile
from html import unescape as html_unescape

import numpy as np
import pypdf
import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.reports.content import SNAPSHOT_EVENTS
from service.reports.svg import OKABE_ITO, STYLES, colour_words
from service.settings import Settings
from service.storage import create_key, migrate, session_scope, store_solution
from solver.clinical.spatiotemporal import spatiotemporal
from solver.dynamics.multibody import load_biorbd
from solver.export.opensim_mot import COLUMNS, read_mot
from solver.measured.gait import PELVIS_FORWARD_OF_TRUNK_DEG
from solver.model.kinematics import refine_nodes
from solver.model.parameters import THETA_INDEX
from solver.model.patient import PatientModel
from solver.ocp.solution import GaitSolution
from worker.runner import run_job

from .service_helpers import REDIS_URL, intervention, served, thesis_model

pytestmark = pytest.mark.slow
# p_nom is the centre of Ω_p here, so the best treatment's search starts from the plan too.
ROLES = {"preop": {"preop"}, "predict": {"preop", "nominal"}, "worst_case": {"preop", "nominal", "worst"},
         "best_treatment": {"preop", "nominal", "best"}, "sweep": {"preop", "nominal", "worst"},
         "classical": {"preop", "nominal", "worst"}}


@pytest.fixture(scope="module")
def finished(tmp_path_factory, preop):
    """A finished job of every type; the clinic's store holds g(p_pre) already (the run's stored
    solution), as it would after any first job of the patient."""
    url = f"sqlite:///{tmp_path_factory.mktemp('reports') / 'gaitplan.db'}"
    migrate(url)
    settings = Settings(DATABASE_URL=url, REDIS_URL=REDIS_URL, report_link_secret="t0p")
    queued: list[str] = []
    app = create_app(settings, enqueue=queued.append)
    keys = {t: create_key(url, t) for t in ("clinic-a", "clinic-b")}
    client = TestClient(app)
    client.headers["Authorization"] = f"Bearer {keys['clinic-a']}"
    assert client.post("/patients", json={"id": "r-1", "model": thesis_model()}).status_code == 201
    with session_scope(url) as s:
        store_solution(s, "clinic-a", "r-1", preop)
    iv = client.post("/patients/r-1/interventions",
                     json=intervention(p=(19.5, 19.5), box=((19.0, 20.0), (19.0, 20.0)))).json()["id"]
    jobs = {}
    for kind in ROLES:
        body = {"type": kind, "patient_id": "r-1"} | ({"intervention_id": iv} if kind != "preop" else {})
        if kind == "sweep":
            body["options"] = {"points_per_axis": 3}
        jid = client.post("/jobs", json=body).json()["id"]
        run_job(queued.pop(), settings)
        job = client.get(f"/jobs/{jid}").json()
        assert job["state"] == "succeeded", job
        jobs[kind] = jid
    return client, jobs, keys, app


def verdict_of(html: str) -> str:
    return re.search(r'<p class="verdict[^"]*" id="verdict">(.*?)</p>', html, re.S).group(1)


def g3(v: float) -> str:
    return f"{v:.3g}"


@pytest.mark.parametrize("kind", list(ROLES))
def test_the_report_of_each_job_type(finished, kind):
    client, jobs, _, _ = finished
    jid = jobs[kind]
    r = client.get(f"/jobs/{jid}/report")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    html, res = r.text, client.get(f"/jobs/{jid}/result").json()
    assert "<script" not in html and "http://" not in html.replace("http://www.w3.org/2000/svg", "")
    v = verdict_of(html)
    expect = {
        "preop": ("Today&#39;s gait", g3(res.get("objective", math.nan))),
        "predict": ("As planned", g3(res.get("objective", math.nan))),
        # The worst point of [19°, 20°]² is p_pre itself: not recommended.
        "worst_case": ("Not recommended", g3(res.get("phi_worst", math.nan))),
        "best_treatment": ("The best intervention", g3(res.get("phi_best", math.nan)), "and the plan&#39;s (",
                           g3(res.get("phi_nominal", math.nan)), "not a clinical one"),
        "sweep": ("Over 9 outcomes of the operation", g3(max((q["value"] for q in res.get("points", [])),
                                                              default=math.nan))),
        "classical": ("classical robust approach", g3(res.get("phi_classical") or math.nan)),
    }[kind]
    for words in expect:
        assert words in v, (kind, v)
    # The table: one row per outcome; its objective cell is the stored solution's objective.
    sols = {s["role"]: s for s in client.get(f"/jobs/{jid}/solutions").json()}
    rows = dict(re.findall(r'<tr data-role="(\w+)">(.*?)</tr>', html, re.S))
    assert set(rows) == ROLES[kind]
    for role, row in rows.items():
        cells = re.findall(r"<td>([^<]*)</td>", row)
        if role in sols:
            assert cells[4] == f"{sols[role]['objective']:.4g}", (role, cells)
    # The engineering charts: 18, one polyline of 22 nodes (two phases × 11) per outcome.
    eng = re.search(r'<section id="trajectories">.*?</section>', html, re.S).group(0)
    charts = re.findall(r'<svg class="chart".*?</svg>', eng, re.S)
    assert len(charts) == 6 + 6 + 4 + 2
    for c in charts:
        series = re.findall(r'class="series" data-label="[^"]+" data-n="(\d+)" points="([^"]*)"', c)
        assert len(series) == len(ROLES[kind])
        assert all(n == "22" and len(p.split()) == 22 for n, p in series)
        assert c.count('class="legend-item"') == len(ROLES[kind])  # every chart carries its legend
    _check_clinical(html, kind, client, jid)
    walkers = re.findall(r'<g class="walker" data-label="[^"]+" data-frames="(\d+)"', html)
    assert len(walkers) == len(ROLES[kind]) and set(walkers) == {"48"}
    assert html.count('<animate attributeName="points"') == 3 * len(ROLES[kind])
    assert len(set(re.findall(r'<animate attributeName="points" dur="([0-9.]+)s"', html))) == 1  # one clock
    frames = re.findall(r'<g class="frame" data-event="([^"]+)"', html)
    assert len(frames) == 4 * len(ROLES[kind]) and frames[:4] == list(SNAPSHOT_EVENTS)
    cells = re.findall(r'class="cell" data-p="[^"]+" data-value="([^"]+)"', html)
    if kind == "sweep":
        assert len(cells) == 9 and max(map(float, cells)) == pytest.approx(res["worst"]["value"], rel=1e-5)
    elif kind in ("worst_case", "best_treatment"):
        assert len(cells) == len(res["evaluations"]) >= 2
        # the cross is drawn in the outcome's colour, and the note calls it by that colour
        style = STYLES["worst" if kind == "worst_case" else "best"]
        cross = re.search(r'<g class="marker" data-label="(?:worst|best) point"><path [^>]*stroke="([^"]+)"', html)
        assert cross.group(1) == style.colour
        assert f"the {colour_words(style.colour)} cross the {'worst' if kind == 'worst_case' else 'best'}" in html
        # the sensitivities in words, with the result's numbers
        sens = re.search(r'<ul id="sensitivity">(.*?)</ul>', html, re.S).group(1)
        d = res["sensitivity"]["nominal"]["per_unit"]["walking_speed"]["knee_left_lower"]
        change = ("each degree of under-correction of the left knee" if kind == "worst_case" else
                  "each degree less correction of the left knee (its extension limit 1° more flexed: 1° more "
                  "residual contracture)")
        assert change in sens and f"{d:+.3g} m/s" in sens
        # a best treatment starts at the plan where the plan lies in its range, as here
        assert "At the plan" in sens and "At the search" not in sens
    else:
        assert not cells
    if kind == "classical":
        assert "Classical robust approach against the Training Approach" in html
        assert g3(res["gap_to_training"]) in html and "Proposition 6.2" in html


def _check_clinical(html: str, kind: str, client, jid: str) -> None:
    """The clinical part, checked against the physics of the stored solutions."""
    sec = re.search(r'<section id="kinematics">.*?</section>', html, re.S).group(0)
    charts = re.findall(r'<svg class="chart".*?</svg>', sec, re.S)
    assert len(charts) == 6  # hip, knee and trunk of each side, each on its own cycle
    for c in charts:
        series = re.findall(r'class="series" data-label="[^"]+" data-n="(\d+)"', c)
        assert len(series) == len(ROLES[kind]) and set(series) == {"51"}  # Hermite samples every 2 %
        assert c.count('class="event"') == len(ROLES[kind]) + 1  # each outcome's foot off, and the normal one
        assert ("class=\"band\"" in c) != ("trunk" in c[:300].lower())  # the normal corridor under hip and knee
    sols = {s["role"]: GaitSolution.from_dict(client.get(s["links"]["json"]).json())
            for s in client.get(f"/jobs/{jid}/solutions").json()}
    model = PatientModel.from_dict(thesis_model())
    rows = re.findall(r'<tr class="measure"><td>([^<]+)<small.*?</td><td>[^<]*</td>(.*?)</tr>', html, re.S)
    table = {w.strip(): re.findall(r"<td[^>]*>([^<]*)</td>", cells) for w, cells in rows}
    order = [r for r in ("preop", "nominal", "best", "worst") if r in ROLES[kind]]
    for i, role in enumerate(order):
        sol = sols.get(role)
        if sol is None:
            continue
        timing = spatiotemporal(sol, model)
        # Physics: the two steps make the stride, which is the pelvis's progression x_end, and speed is x_end / T2.
        assert sum(timing.step_length_m.values()) == pytest.approx(timing.stride_length_m, abs=1e-3)
        assert timing.stride_length_m == pytest.approx(model.gait.x_end, abs=1e-4)
        # (7.22), (7.24c): the swing foot is never below the floor in mid swing, nor higher than a leg;
        # and it is the swinging foot: at mid phase 1 the right (stance) foot is on the floor, the left above it
        assert all(-1e-4 < h < 0.5 for h in timing.swing_clearance_m.values()), timing.swing_clearance_m
        from solver.model.kinematics import POINT_NAMES, joint_points, positions_at

        mid = joint_points(model.with_p(sol.p), positions_at(sol, np.array([sol.T1 / 2])))[0]
        assert abs(mid[POINT_NAMES.index("foot_right"), 1]) < 1e-4
        assert mid[POINT_NAMES.index("foot_left"), 1] >= timing.swing_clearance_m["left"] - 1e-9
        speed = next(v for w, v in table.items() if w.startswith("walking speed"))
        assert float(speed[i]) == pytest.approx(timing.speed_m_s, abs=0.006)
        # The knee's range of motion over the cycle, from the dense motion of the nodes.
        t, q = refine_nodes(sol, 20)
        rom = math.degrees(float(np.ptp(q[:, 4])))
        assert float(table["knee range of motion over the cycle, left (°)"][i]) == pytest.approx(rom, abs=0.3)
    head = re.search(r'<strong id="clinical-headline">(.*?)</strong>', html, re.S)
    if kind in ("predict", "worst_case", "best_treatment", "sweep"):
        # the verdict's box names what worsens clinically as planned, as the table judges it
        worse = re.findall(r'<td class="worsens" data-role="nominal">', html)
        past = re.findall(r'<td class="moves past normal" data-role="nominal">', html)
        judged = re.findall(r'<td class="[^"]+" data-role="nominal">', html)
        assert head is not None
        text = html_unescape(head.group(1))
        if worse:
            assert text.startswith(f"But as planned, {len(worse)} of the {len(judged)} clinical measures "
                                   f"{'worsens' if len(worse) == 1 else 'worsen'} against today"), text
        elif past:
            assert text.startswith(f"But as planned, none of the {len(judged)} clinical measures worsens"), text
        else:  # nothing worse as planned; the analysis's answer may still worsen some
            assert (text.startswith("No clinical measure worsens") and "as planned: " in text
                    or text.startswith("As planned: ") and "none worsens. But " in text), text
    else:
        assert head is None
    if {"preop", "nominal"} <= ROLES[kind]:
        assert re.search(r'<div id="clinical-verdict">\s*<p>As planned, against today', html)
        assert "judged by" in html
        changes = re.findall(r'<td class="(improves|worsens|unchanged|moves past normal)" data-role="nominal">\1</td>',
                             html)
        held = [w for w, cells in rows if "§" in cells]  # held at (7.19)'s limit: not judged
        assert len(changes) == len(rows) - len(held) and len(held) >= 2, held


def test_the_mot_file_is_the_solution_in_degrees(finished):
    client, jobs, _, _ = finished
    for s in client.get(f"/jobs/{jobs['worst_case']}/solutions").json():
        r = client.get(s["links"]["mot"])
        assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
        mot = read_mot(r.text)
        assert mot.header["version"] == "1" and mot.header["inDegrees"] == "yes"
        assert mot.columns == list(COLUMNS) and int(mot.header["nRows"]) == len(mot.data)
        assert int(mot.header["nColumns"]) == len(COLUMNS)
        sol = GaitSolution.from_dict(client.get(s["links"]["json"]).json())
        t = mot.data[:, 0]
        assert np.all(np.diff(t) > 0) and t[0] == 0 and t[-1] == pytest.approx(sol.T2)
        assert len(t) == 2 * 10 * 5 + 1  # every shooting node and 4 Hermite samples between them
        for ph in sol.phases:
            for tk, x in zip(ph.t, ph.x, strict=True):
                row = mot.data[np.argmin(np.abs(t - tk))]
                assert row[0] == pytest.approx(tk, abs=1e-9)
                d = math.radians(PELVIS_FORWARD_OF_TRUNK_DEG)  # the anatomical pelvis, forward of the trunk
                c, sn = math.cos(x[2] - d), math.sin(x[2] - d)
                hip_to_pelvis = (0.0707 * c - 0.0661 * sn, 0.0707 * sn + 0.0661 * c)  # gait2392's pelvis origin
                shank = [x[2] + x[3] - x[4], x[2] + x[5] - x[6]]  # from the vertical: the flat foot's ankle is −this
                want = [math.degrees(x[2] - d), x[0] + hip_to_pelvis[0], x[1] + hip_to_pelvis[1],
                        math.degrees(x[3] + d), -math.degrees(x[4]), math.degrees(x[5] + d), -math.degrees(x[6]),
                        -math.degrees(shank[0]), -math.degrees(shank[1]), math.degrees(d)]
                # pelvis + hip + knee + ankle: the foot's orientation in the room is level
                assert want[0] + want[3] + want[4] + want[7] == pytest.approx(0.0, abs=1e-9)
                assert row[1:] == pytest.approx(want, abs=1e-6)
        assert all("=" not in line for line in mot.lines)  # OpenSim would read a key from free text


def test_the_biomod_files_load_in_biorbd(finished):
    client, jobs, _, _ = finished
    sid = client.get(f"/jobs/{jobs['preop']}/solutions").json()[0]["id"]
    for phase, foot in ((1, "RightFootContact"), (2, "LeftFootContact")):
        text = client.get(f"/solutions/{sid}/model.bioMod", params={"phase": phase}).text
        m = load_biorbd(text)
        assert m.nbQ() == 7 and [n.to_string() for n in m.contactNames()][0].startswith(foot)
    r = client.get(f"/solutions/{sid}/model.bioMod", params={"phase": 3})
    assert r.status_code == 422 and "phase" in r.text


def test_the_job_zip_holds_report_result_and_every_solution(finished):
    client, jobs, _, _ = finished
    jid = jobs["worst_case"]
    job = client.get(f"/jobs/{jid}").json()
    assert job["links"]["report"] == f"/jobs/{jid}/report" and job["links"]["export_zip"] == f"/jobs/{jid}/export.zip"
    r = client.get(job["links"]["export_zip"])
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    z = zipfile.ZipFile(io.BytesIO(r.content))
    names = set(z.namelist())
    assert {"report.html", "result.json", "request.json", "model-phase1.bioMod", "model-phase2.bioMod",
            "solutions/index.json"} <= names
    assert json.loads(z.read("result.json")) == client.get(f"/jobs/{jid}/result").json()
    assert verdict_of(z.read("report.html").decode()) == verdict_of(client.get(f"/jobs/{jid}/report").text)
    listed = client.get(f"/jobs/{jid}/solutions").json()
    for s in listed:
        for ext in ("json", "csv", "mot"):
            assert f"solutions/{s['id']}-{s['role']}.{ext}" in names
    assert len(json.loads(z.read("solutions/index.json"))) == len(listed)


def test_every_sweep_point_is_listed_with_the_job(finished):
    client, jobs, _, _ = finished
    listed = client.get(f"/jobs/{jobs['sweep']}/solutions").json()
    points = {tuple(round(v, 6) for v in s["p_deg"]) for s in listed if s["role"] == "solve"}
    assert len(points) == 9  # the cache hits included


def test_reports_and_solutions_are_the_tenants_own(finished):
    client, jobs, keys, _ = finished
    jid = jobs["worst_case"]
    sid = client.get(f"/jobs/{jid}/solutions").json()[0]["id"]
    other, nobody = {"Authorization": f"Bearer {keys['clinic-b']}"}, {"Authorization": ""}
    paths = [("get", f"/jobs/{jid}/report"), ("get", f"/jobs/{jid}/export.zip"), ("post", f"/jobs/{jid}/report-link"),
             ("get", f"/solutions/{sid}"), ("get", f"/solutions/{sid}.csv"), ("get", f"/solutions/{sid}/export.mot"),
             ("get", f"/solutions/{sid}/model.bioMod")]
    for method, path in paths:
        assert getattr(client, method)(path, headers=other).status_code == 404, path
        assert getattr(client, method)(path, headers=nobody).status_code == 401, path
    # A signed link opens the report and the ZIP without a key, for that job only, unaltered.
    link = client.post(f"/jobs/{jid}/report-link").json()
    token = link["url"].split("token=")[1]
    assert client.get(link["url"], headers=nobody).status_code == 200
    page = client.get(link["url"], headers=nobody).text
    assert f'/jobs/{jid}/export.zip?token={token}' in page
    # no link on that page that would need the key the viewer does not have
    assert 'href="/solutions/' not in page and f'href="/jobs/{jid}/result"' not in page
    assert 'href="/solutions/' in client.get(f"/jobs/{jid}/report").text
    assert client.get(f"/jobs/{jid}/export.zip", params={"token": token}, headers=nobody).status_code == 200
    assert client.get(f"/jobs/{jobs['sweep']}/report", params={"token": token}, headers=nobody).status_code == 404
    altered = token[:-1] + ("1" if token[-1] == "0" else "0")
    assert client.get(f"/jobs/{jid}/report", params={"token": altered}, headers=nobody).status_code == 404


def test_an_unfinished_job_reports_its_state_and_refreshes(finished):
    client, _, _, _ = finished
    jid = client.post("/jobs", json={"type": "preop", "patient_id": "r-1"}).json()["id"]
    html = client.get(f"/jobs/{jid}/report").text
    assert "The analysis is queued" in verdict_of(html) and 'http-equiv="refresh"' in html
    assert client.get(f"/jobs/{jid}/export.zip").status_code == 409


@pytest.mark.browser
def test_a_browser_shows_the_report(finished, tmp_path):
    """Headless Chromium opens a signed report link served over HTTP by uvicorn."""
    from PIL import Image
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, "Chromium is not installed (.ci/run installs Debian's chromium)"
    client, jobs, _, app = finished
    jid = jobs["worst_case"]
    link = client.post(f"/jobs/{jid}/report-link").json()["url"]
    expected = re.sub(r"<[^>]+>", "", verdict_of(client.get(f"/jobs/{jid}/report").text)).replace("&#39;", "'")
    with served(app) as base, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 1000})
        assert page.goto(f"{base}{link}").status == 200
        shot = tmp_path / "report.png"
        page.screenshot(path=str(shot))
        assert page.inner_text("#verdict").strip() == expected.strip()
        box = page.locator("#verdict").bounding_box()
        assert box and 0 <= box["y"] and box["y"] + box["height"] <= 1000
        # The animation runs: the left leg is elsewhere 0.3 s later.
        leg = "document.querySelector('svg.walkers .limb-left')"
        page.evaluate(f"{leg}.ownerSVGElement.pauseAnimations(); {leg}.ownerSVGElement.setCurrentTime(0.05)")
        a = page.evaluate(f"Array.from({leg}.animatedPoints).map(p => [p.x, p.y])")
        page.evaluate(f"{leg}.ownerSVGElement.setCurrentTime(0.35)")
        b = page.evaluate(f"Array.from({leg}.animatedPoints).map(p => [p.x, p.y])")
        assert len(a) == 3 and np.abs(np.subtract(a, b)).max() > 1.0
        sizes = page.evaluate("Array.from(document.querySelectorAll('svg'))"
                              ".map(s => s.getBoundingClientRect().width)")
        assert len(sizes) >= 20 and min(sizes) > 100
        # On a tablet in portrait the page fits its width (the wide table scrolls in its own box).
        page.set_viewport_size({"width": 768, "height": 1024})
        assert page.evaluate("document.documentElement.scrollWidth") <= 768
        # Printed on A4: the download links are left out, the verdict stays.
        page.emulate_media(media="print")
        assert page.evaluate("getComputedStyle(document.querySelector('#downloads')).display") == "none"
        assert page.locator("#verdict").is_visible()
        # On A4 (186 mm between the margins = 703 CSS px) every chart's tick labels print at 7 pt or more.
        page.set_viewport_size({"width": 703, "height": 1000})
        ticks = page.evaluate("""Array.from(document.querySelectorAll('svg.chart')).map(s => {
            const k = s.getBoundingClientRect().width / s.viewBox.baseVal.width;
            return parseFloat(getComputedStyle(s.querySelector('text.tk')).fontSize) * k * 0.75; })""")
        assert len(ticks) >= 24 and min(ticks) >= 7.0, min(ticks)
        pdf = page.pdf(format="A4")
        browser.close()
    pages = [pg.extract_text() for pg in pypdf.PdfReader(io.BytesIO(pdf)).pages]
    assert len(pages) >= 4
    for k, text in enumerate(pages, start=1):  # the patient, the plan and the page number on every page
        flat = " ".join(text.split())
        assert "Patient r-1" in flat and "19.5° planned" in flat, (k, flat[:300])
        assert f"page {k} of {len(pages)}" in flat, (k, flat[-300:])
    img = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert img.shape[:2] == (1000, 1280) and img.std() > 20  # not blank
    top, left = int(box["y"]) + 3, int(box["x"]) + 2
    blue = tuple(int(OKABE_ITO["blue"][i:i + 2], 16) for i in (1, 3, 5))
    assert tuple(img[top, left].astype(int)) == blue  # the verdict's blue border is on screen
    region = img[int(box["y"]):int(box["y"] + box["height"]), int(box["x"] + 10):int(box["x"] + box["width"])]
    assert (region.mean(axis=2) < 100).mean() > 0.01  # and dark text is written in it


def test_the_report_of_a_switched_gait_job(tmp_path):
    """Fig. 7.4 and friends: the mode sequence, α and θ over time, coordinates and velocities with
    the impact jumps, the torques and the deviation from binary per iteration — each with data."""
    url = f"sqlite:///{tmp_path / 'gaitplan.db'}"
    migrate(url)
    settings = Settings(DATABASE_URL=url, REDIS_URL=REDIS_URL)
    queued: list[str] = []
    client = TestClient(create_app(settings, enqueue=queued.append))
    client.headers["Authorization"] = f"Bearer {create_key(url, 'clinic-a')}"
    assert client.post("/patients", json={"id": "sw-1", "model": thesis_model()}).status_code == 201
    r = client.post("/jobs", json={"type": "switched_gait", "patient_id": "sw-1",
                                   "options": {"homotopy_iterations": 2, "indicators": "omniscient"}})
    assert r.status_code == 202, r.text
    run_job(queued.pop(), settings)
    job = client.get(f"/jobs/{r.json()['id']}").json()
    assert job["state"] == "succeeded", job
    res = client.get(f"/jobs/{job['id']}/result").json()
    assert res["homotopy_iterations"] == 2 and res["mode_sequence"] == [1, 2, 1, 2]
    html = client.get(f"/jobs/{job['id']}/report").text
    v = verdict_of(html)
    assert "The walker walks 1.80 m" in v and "4 steps" in v and "3 switches" in v
    phases = re.findall(r"<tr><td>(\d)</td><td>(left|right) foot down</td>", html)
    assert [side for _, side in phases] == ["left", "right", "left", "right"]
    charts = re.findall(r'<svg class="chart".*?</svg>', html, re.S)
    assert len(charts) == 4 + 4 + 4 + 2 + 1
    n = len(res["trajectory"]["grid"])
    for c in charts:
        series = re.findall(r'class="series" data-label="[^"]+" data-n="(\d+)" points="([^"]*)"', c)
        assert series and all(int(k) >= 2 for k, _ in series)
    alpha = re.findall(r'data-label="α_1" data-n="(\d+)"', html)
    assert alpha == [str(2 * (n - 1))]  # a step line: every interval's value at both of its ends
    bad = client.post("/jobs", json={"type": "switched_gait", "patient_id": "sw-1",
                                     "options": {"indicators": "involved"}})
    assert bad.status_code == 422 and "indicators" in bad.text


def test_the_sensitivity_sentence_names_the_assessed_measure():
    """With an assessment other than the objective, the sentence gives dφ/dp of that assessment
    (the result's ``phi``), and the model's cost separately."""
    from service.reports.certainty import sensitivity_lines
    from service.reports.content import ReportInput

    # per_unit as analysis_sensitivity gives it: every assessment, the analysed one too
    sens = {"p_deg": [5.0], "per_unit": {"objective": {"knee_left_lower": 0.00505},
                                         "peak_knee_torque": {"knee_left_lower": 0.199},
                                         "effort": {"knee_left_lower": 0.01}},
            "phi": {"knee_left_lower": 0.199}, "nearly_active": 0, "kkt_residual": 1e-15}
    result = {"assessment": {"name": "peak_knee_torque", "unit": "N·m", "description": "", "worse": "higher"},
              "sensitivity": {"nominal": sens, "worst": sens | {"p_deg": [8.0]}}}
    r = ReportInput(job_id="j", type="worst_case", state="succeeded", patient_id="p",
                    model={"parameters": ["knee_left_lower"]}, intervention=None, result=result, error=None,
                    finished_at=None)
    lines = sensitivity_lines(r)
    assert len(lines) == 2 and lines[0].startswith("At the plan") and lines[1].startswith("At the worst case")
    assert all("the assessed peak knee torque by +0.199 N·m" in x and "the model's cost φ by +0.00505" in x
               for x in lines)
    # walking speed is among the clinical measures the sentence names anyway: not twice
    speed = {"name": "walking_speed", "unit": "m/s", "description": "", "worse": "lower"}
    both = sens | {"per_unit": {**sens["per_unit"], "walking_speed": {"knee_left_lower": 0.003}},
                   "phi": {"knee_left_lower": 0.003}}
    lines = sensitivity_lines(dataclasses.replace(r, result={"assessment": speed, "sensitivity": {"nominal": both}}))
    assert "walking speed by +0.003 m/s" in lines[0] and "the assessed" not in lines[0]
    # a nearly singular KKT system is said to be one
    doubtful = sens | {"kkt_residual": 3e-4}
    lines = sensitivity_lines(dataclasses.replace(r, result=result | {"sensitivity": {"worst": doubtful}}))
    assert lines[-1] == ("At the worst case, the derivatives rest on a nearly singular linear system (relative "
                         "residual 3.0e-04) and may be inexact.")
    nan = sensitivity_lines(dataclasses.replace(r, result=result | {"sensitivity": {"worst": sens | {
        "kkt_residual": float("nan")}}}))
    assert "nearly singular linear system (relative residual nan)" in nan[-1]


def test_the_sensitivity_sentence_says_better_or_worse():
    """Each clinical change is said to be better or worse by the measure's direction: speed is
    better higher; knee angles are better nearer normal, which depends on the gait at that point
    (swing flexion 16° against a normal 60°: more is towards normal; 30° at initial contact
    against 5°: more is away from it)."""
    from service.reports.certainty import sensitivity_lines
    from service.reports.clinical import Clinical
    from service.reports.content import ReportInput
    from solver.clinical.assess import ClinicalPicture
    from solver.clinical.measures import MEASURES, Value
    from solver.clinical.normative import Normal

    m = {x.name: x for x in MEASURES}
    name = "knee_left_lower"
    sens = {"p_deg": [5.0], "nearly_active": 0, "kkt_residual": 1e-15, "per_unit": {
        "walking_speed": {name: -0.0096}, "knee_flexion_peak_swing_left": {name: 0.694},
        "knee_flexion_at_initial_contact_left": {name: 0.996}}}
    values = {"knee_flexion_peak_swing_left": Value(m["knee_flexion_peak_swing"], "left", 16.0, Normal(60.0, 5.0)),
              "knee_flexion_at_initial_contact_left": Value(m["knee_flexion_at_initial_contact"], "left", 30.0,
                                                            Normal(5.0, 5.0))}
    pic = ClinicalPicture(cycles={}, timing=None, profile=None, values=values, group=None)  # type: ignore[arg-type]
    r = ReportInput(job_id="j", type="worst_case", state="succeeded", patient_id="p", model={"parameters": [name]},
                    intervention=None, result={"sensitivity": {"nominal": sens}}, error=None, finished_at=None)
    line = sensitivity_lines(r, Clinical({"nominal": pic}))[0]
    assert "walking speed by −0.0096 m/s (worse)" in line
    assert "peak left knee flexion in swing by +0.69° (towards normal)" in line
    assert "left knee flexion at initial contact by +1.00° (away from normal)" in line
    assert "(better)" not in sensitivity_lines(r)[0].replace("(worse)", "") and "normal)" not in sensitivity_lines(r)[0]
    # Over a searched range of [4°, 7°] (3 degrees): 0.0096 m/s per degree stays below half the 0.1 m/s that
    # counts, 0.69° of swing flexion below half the 5° of angle measurement error; 1.00° at initial contact does not
    spec = {"parameters": [name], "p_nominal_deg": [5.0], "box_deg": [[4.0, 7.0]]}
    ranged = dataclasses.replace(r, intervention=spec)
    lines = sensitivity_lines(ranged, Clinical({"nominal": pic}))
    assert "walking speed by −0.0096 m/s (small by the straight-line estimate)" in lines[0]
    assert "peak left knee flexion in swing by +0.69° (small by the straight-line estimate)" in lines[0]
    assert "left knee flexion at initial contact by +1.00° (away from normal)" in lines[0]
    assert lines[-1].startswith("A change marked small stays below half the smallest change that counts clinically")
    wide = sensitivity_lines(dataclasses.replace(r, intervention={**spec, "box_deg": [[2.0, 9.0]]}),
                             Clinical({"nominal": pic}))
    assert "(small" not in wide[0]  # 7 × 0.69° = 4.8°: under the 5° threshold, not under half of it
    fixed = dataclasses.replace(r, intervention={**spec, "box_deg": [[5.0, 5.0]]})  # nothing varies: no label
    assert "(small" not in sensitivity_lines(fixed, Clinical({"nominal": pic}))[0]
    # a solved gait in the range whose swing peak differs by 6°: the derivative's estimate does not hold
    far = ClinicalPicture(cycles={}, timing=None, profile=None, group=None,  # type: ignore[arg-type]
                          values=values | {"knee_flexion_peak_swing_left": Value(
                              m["knee_flexion_peak_swing"], "left", 22.0, Normal(60.0, 5.0))})
    lines = sensitivity_lines(ranged, Clinical({"nominal": pic, "worst": far}))
    assert "peak left knee flexion in swing by +0.69° (towards normal)" in lines[0]
    assert "walking speed by −0.0096 m/s (small by the straight-line estimate)" in lines[0]
    # two knees at once: 4° × 0.008 m/s each stays below half of 0.1 m/s, both together do not
    both = ["knee_left_lower", "knee_right_lower"]
    two = {"p_deg": [5.0, 5.0], "nearly_active": 0, "kkt_residual": 1e-15,
           "per_unit": {"walking_speed": {n: 0.008 for n in both}}}
    r2 = dataclasses.replace(r, model={"parameters": both}, result={"sensitivity": {"nominal": two}},
                             intervention={"parameters": both, "p_nominal_deg": [5.0, 5.0],
                                           "box_deg": [[3.0, 7.0], [3.0, 7.0]]})
    assert not any("(small" in x for x in sensitivity_lines(r2, Clinical({"nominal": pic})))
    one = dataclasses.replace(r2, model={"parameters": both[:1]}, intervention={
        "parameters": both[:1], "p_nominal_deg": [5.0], "box_deg": [[3.0, 7.0]]},
        result={"sensitivity": {"nominal": {**two, "p_deg": [5.0]}}})
    assert "(small by the straight-line estimate)" in sensitivity_lines(one, Clinical({"nominal": pic}))[0]


def test_the_sensitivity_sentence_names_the_other_knee_where_it_moves_more():
    """Under-correcting the left knee raises the right knee's swing peak more than the left's: both are said;
    the other side is said too where it moves at least half as much, not where it moves less than that."""
    from service.reports.certainty import sensitivity_lines
    from service.reports.content import ReportInput

    name = "knee_left_lower"
    per = {"knee_flexion_peak_swing_left": {name: 0.28}, "knee_flexion_peak_swing_right": {name: 0.52},
           "knee_flexion_at_initial_contact_left": {name: 0.99}, "knee_flexion_at_initial_contact_right": {name: 0.1}}
    r = ReportInput(job_id="j", type="worst_case", state="succeeded", patient_id="p", model={"parameters": [name]},
                    intervention=None, error=None, finished_at=None, result={"sensitivity": {"nominal": {
                        "p_deg": [5.0], "nearly_active": 0, "kkt_residual": 1e-15, "per_unit": per}}})
    line = sensitivity_lines(r)[0]
    assert "peak left knee flexion in swing by +0.28°, peak right knee flexion in swing by +0.52°" in line, line
    assert "right knee flexion at initial contact" not in line  # 0.1 beside 0.99
    assert "left knee flexion at initial contact by +0.99°" in line
    near = dict(per, knee_flexion_peak_swing_left={name: 0.90}, knee_flexion_peak_swing_right={name: 0.88})
    r3 = dataclasses.replace(r, result={"sensitivity": {"nominal": {**r.result["sensitivity"]["nominal"],
                                                                    "per_unit": near}}})
    assert "peak right knee flexion in swing by +0.88°" in sensitivity_lines(r3)[0]
    mass = "upper_body_mass"  # no side: each measure once
    r2 = dataclasses.replace(r, model={"parameters": [mass]}, result={"sensitivity": {"nominal": {
        "p_deg": [30.0], "nearly_active": 0, "kkt_residual": 1e-15, "per_unit": {"walking_speed": {mass: 0.5}}}}})
    assert sensitivity_lines(r2)[0].count("walking speed by") == 1, sensitivity_lines(r2)


def test_a_sensitivity_that_could_not_be_computed_is_said_so():
    """Where the worst case's sensitivities failed, the plan's sentence stays and one line says why."""
    from service.reports.certainty import sensitivity_lines
    from service.reports.content import ReportInput

    sens = {"p_deg": [5.0], "per_unit": {"objective": {"knee_left_lower": 0.005}}, "nearly_active": 0,
            "kkt_residual": 1e-15}
    result = {"sensitivity": {"nominal": sens}, "sensitivity_errors": {"worst": "RuntimeError: NaN detected"}}
    lines = sensitivity_lines(ReportInput(
        job_id="j", type="worst_case", state="succeeded", patient_id="p", model={"parameters": ["knee_left_lower"]},
        intervention=None, result=result, error=None, finished_at=None))
    assert lines[0].startswith("At the plan")
    assert lines[1] == ("At the worst case, how the outcome changes with the operation's parameters could not be "
                        "computed; the worst case itself is unaffected.")
    assert all("RuntimeError" not in x for x in lines)
    # with no sensitivity left, no sentence about where "these derivatives" hold
    none = {"sensitivity": {}, "sensitivity_errors": {"nominal": "x", "worst": "y"},
            "starts": [{"method_note": "φ(g(p)) is not smooth there"}]}
    lines = sensitivity_lines(ReportInput(
        job_id="j", type="worst_case", state="succeeded", patient_id="p", model={"parameters": ["knee_left_lower"]},
        intervention=None, result=none, error=None, finished_at=None))
    assert len(lines) == 2 and not any("these derivatives" in x for x in lines)


def test_the_sensitivity_sentence_speaks_of_a_parameters_own_step():
    """A stiffness is no contracture, and a strength changes by 10 N·m, not by 1: the sentence
    takes the parameter's homotopy step (the registry's) and scales the derivative with it."""
    from service.reports.certainty import sensitivity_lines
    from service.reports.content import ReportInput

    def lines(name: str, d: float) -> list[str]:
        sens = {"p_deg": [40.0], "per_unit": {"objective": {name: d}, "walking_speed": {name: d}},
                "nearly_active": 0, "kkt_residual": 1e-15}
        return sensitivity_lines(ReportInput(
            job_id="j", type="worst_case", state="succeeded", patient_id="p", model={"parameters": [name]},
            intervention=None, result={"sensitivity": {"nominal": sens}}, error=None, finished_at=None))

    strength = lines("knee_left_tau_max", 0.001)[0]
    assert "each 10 N·m more of" in strength and "walking speed by +0.01 m/s" in strength
    stiffness = lines("knee_left_c_lower", 0.001)[0]
    assert "contracture" not in stiffness and "under-correction" not in stiffness and "each 5 1/rad more" in stiffness


def test_the_sensitivity_sentence_says_where_the_point_lies_against_the_plan_and_full_extension():
    """+1° of a knee's residual contracture is under-correction at or above the plan, less
    over-correction below it, and less hyperextension below 0°: the words follow the point."""
    from service.reports.certainty import sensitivity_lines
    from service.reports.content import ReportInput

    def line(kind: str, role: str, at: float, plan: float) -> str:
        sens = {"p_deg": [at], "per_unit": {"objective": {"knee_right_lower": 0.002}}, "nearly_active": 0,
                "kkt_residual": 1e-15}
        return sensitivity_lines(ReportInput(
            job_id="j", type=kind, state="succeeded", patient_id="p", model={"parameters": ["knee_right_lower"]},
            intervention=None, result={"sensitivity": {role: sens}, "p_nominal_deg": [plan]}, error=None,
            finished_at=None))[0]

    assert "each degree of under-correction of the right knee (1° more residual contracture)" in \
        line("worst_case", "nominal", 5.0, 5.0)
    assert "each degree of under-correction of the right knee (1° more residual contracture)" in \
        line("worst_case", "worst", 10.0, 5.0)
    below = line("worst_case", "worst", 2.0, 5.0)
    assert "each degree less over-correction of the right knee (1° more residual contracture)" in below
    assert "under-correction" not in below
    hyper = line("worst_case", "worst", -6.0, 0.0)
    assert "each degree less over-correction of the right knee (1° less hyperextension)" in hyper
    assert "more residual contracture" not in hyper
    assert "(its extension limit 1° more flexed: 1° less hyperextension)" in line("best_treatment", "best", -3.0, 0.0)


@pytest.mark.parametrize(("note", "words"), [
    ("the gradient search stopped: lower level at knee_left_lower = 11.46°, knee_right_lower = 11.46° could not be "
     "solved: no gait",
     "In one search a step of the gradient search reached no gait, or the gait's derivatives could not be computed, "
     "and the search by trial points alone (BOBYQA) was run instead from its start."),
    ("the gradient predicts a change of 0.01 between two evaluations, the values change by 0.002: φ(g(p)) is not "
     "smooth there (an active-set change, or another branch of local gaits)",
     "In one search the gradients disagreed with the values (the gait's constraints switch there, or the gait changes "
     "to another of its possible forms), and the search by trial points alone (BOBYQA) was run instead from its "
     "start."),
    ("the gradient predicts a change of 0.01 between two evaluations, the values change by 0.002, and φ(g(p)) could "
     "not be confirmed smooth: the check's 8 midpoint solves were spent",
     "In one search the gradients disagreed with the values over a step, and the check could not tell whether the "
     "gait's constraints switch there or the outcome merely curves, and the search by trial points alone (BOBYQA) "
     "was run instead from its start."),
    ("the smoothness check found objective = 0.1955 at knee_left_lower = -9.375°, knee_right_lower = -6.25°, beyond "
     "the answer of the search's last run (0.1958): φ(g(p)) has several local optima along the path",
     "In one search the gradient search kept coming upon better points than the ones it settled on (the outcome has "
     "several local optima in the range), and the search by trial points alone (BOBYQA) was run instead from its "
     "start."),
])
def test_how_sure_says_why_bobyqa_took_over(note, words):
    """The method sentence names the method that found the answer; the reason BOBYQA took over is
    the start's own, not one the label implies."""
    from service.reports.certainty import how_sure
    from service.reports.content import ReportInput

    start = {"method": "gradient, then bobyqa", "method_note": note, "value_best": 0.3, "status": "success"}
    result = {"method": "gradient, then bobyqa", "starts": [start], "lower_level_solves": 12,
              "upper_level_evaluations": 14, "p_worst_deg": [10.0, 10.0]}
    r = ReportInput(job_id="j", type="worst_case", state="succeeded", patient_id="p",
                    model={"parameters": ["knee_left_lower", "knee_right_lower"]}, intervention=intervention(),
                    result=result, error=None, finished_at=None)
    lines = how_sure(r)
    assert lines[0] == ("One search explored the range of outcomes the operation may have (14 points assessed, 12 "
                        "gaits solved for them, the others' found before); the answer came from a search guided by how "
                        "the gait changes with each "
                        "parameter (the gradient method), then one by trial points alone (BOBYQA)."), lines[0]
    assert words in lines
    assert sum("constraints switch" in x for x in lines) == ("smooth there" in note or "confirmed smooth" in note)
    failed = dataclasses.replace(r, result={**result, "lower_level_failures": 1})
    assert "(14 points assessed, 11 gaits solved for them, the others' found before)" in how_sure(failed)[0]
    one = dataclasses.replace(r, result={**result, "lower_level_solves": 1, "upper_level_evaluations": 1})
    assert "(1 point assessed, 1 gait solved for it)" in how_sure(one)[0]
    cached = dataclasses.replace(r, result={**result, "lower_level_solves": 0, "upper_level_evaluations": 2})
    assert "(2 points assessed, every one from gaits solved before)" in how_sure(cached)[0]
    assert "At 1 more point the solver found no gait; the answer is taken over the gaits it found." in how_sure(failed)
    kept = dataclasses.replace(r, result={**result, "method": "gradient", "starts": [start | {"method": "gradient"}]})
    assert any(x.endswith("the gradient's answer was kept (option method 'gradient'), and it may not be the worst "
                          "case: method 'auto' or 'bobyqa' would search on.") for x in how_sure(kept))
    at_limit = start | {"nlopt_result": "maximum evaluations reached"}
    limited = dataclasses.replace(r, result={**result, "starts": [at_limit]})
    assert ("One search stopped at its limit of evaluations before it converged: the answer is the "
            "worst gait found so far, and the true worst case may be worse.") in how_sure(limited)


def test_the_verdict_names_its_measure_with_its_unit():
    """A best treatment judged by walking speed gives m/s, and says when even the best found is
    worse than today; a worst case judged by it is 'by the model's walking speed', not 'by the cost'."""
    from service.reports.content import ReportInput
    from service.reports.verdicts import verdict

    spec = {"parameters": ["knee_left_lower"], "p_nominal": [5.0], "box": [[0.0, 12.0]],
            "assessment": "walking_speed"}

    def said(kind: str, result: dict) -> str:
        return verdict(ReportInput(job_id="j", type=kind, state="succeeded", patient_id="p",
                                   model={"parameters": ["knee_left_lower"]}, intervention=spec, result=result,
                                   error=None, finished_at=None))

    best = said("best_treatment", {"p_best_deg": [12.0], "phi_best": 0.798, "phi_preop": 0.83, "margin": -0.032})
    assert "walking speed = 0.798 m/s, against today's model gait's 0.83 m/s" in best
    assert "Even this one is worse than today's gait by the model's walking speed" in best
    better = said("best_treatment", {"p_best_deg": [0.0], "phi_best": 0.9, "phi_preop": 0.83, "margin": 0.07})
    assert "Even this one" not in better and "not a target" not in better  # on the edge at 0°: no over-correction
    spec["box"] = [[-5.0, 12.0]]
    recurvatum = said("best_treatment", {"p_best_deg": [-5.0], "phi_best": 0.9, "phi_preop": 0.83, "margin": 0.07})
    assert "−5° (5° of hyperextension allowed: an over-correction) — at the edge of the range, an over-correction " \
        "into hyperextension the model does not penalise: not a target" in recurvatum, recurvatum
    worst = said("worst_case", {"p_worst_deg": [9.0], "phi_worst": 0.85, "phi_preop": 0.83, "verdict": "recommended",
                                "starts": [{}]})
    assert worst.startswith("Recommended by the model's walking speed alone, not by a clinical judgement")
    assert "0.85 m/s" in worst


def test_a_parameter_held_fixed_is_not_on_the_edge():
    """A zero-width range (a parameter the analysis holds) has no edge: with the other knee inside its
    range, the answer lies inside the uncertainty set."""
    from service.reports.certainty import how_sure
    from service.reports.content import ReportInput

    result = {"method": "gradient", "starts": [{"method": "gradient", "value_best": 0.3, "status": "success"}],
              "lower_level_solves": 3, "upper_level_evaluations": 3, "p_worst_deg": [5.0, 3.0]}
    r = ReportInput(job_id="j", type="worst_case", state="succeeded", patient_id="p",
                    model={"parameters": ["knee_left_lower", "knee_right_lower"]},
                    intervention=intervention(p=(5.0, 5.0), box=((5.0, 5.0), (0.0, 10.0))), result=result,
                    error=None, finished_at=None)
    lines = how_sure(r)
    assert "The answer lies inside the uncertainty set, not on its edge." in lines
    assert not any("on the edge" in x for x in lines)
    edge = dataclasses.replace(r, result=result | {"p_worst_deg": [5.0, 10.0]})
    line = next(x for x in how_sure(edge) if "on the edge" in x)
    assert "right knee flexion contracture at the 10° end (upper) of the range searched" in line
    assert "left knee" not in line
    # a best treatment on an edge of hyperextension is an over-correction, not a reason to search wider
    best = dataclasses.replace(r, type="best_treatment", result=result | {"p_best_deg": [5.0, 0.0]},
                               intervention=intervention(p=(5.0, 0.0), box=((5.0, 5.0), (-3.0, 10.0))))
    best = dataclasses.replace(best, result=best.result | {"p_best_deg": [5.0, -3.0]})
    line = next(x for x in how_sure(best) if "on the edge" in x)
    assert "at the −3° end (lower)" in line and "over-correction into hyperextension" in line
    assert "wider range" not in line


def test_how_sure_says_where_the_shown_gait_came_from():
    """An answer taken from the store (an earlier analysis's gait at that p) is not said to be
    reached from the planned gait."""
    from service.reports.certainty import how_sure
    from service.reports.content import ReportInput

    start = {"method": "gradient", "value_best": 0.3, "status": "success"}
    ev = {"p_deg": [10.0, 10.0], "route": "memory", "value": 0.3}
    result = {"method": "gradient", "starts": [start], "lower_level_solves": 0, "upper_level_evaluations": 2,
              "p_worst_deg": [10.0, 10.0], "p_nominal_deg": [5.0, 5.0],
              "evaluations": [{"p_deg": [5.0, 5.0], "route": "memory", "value": 0.2}, ev]}
    r = ReportInput(job_id="j", type="worst_case", state="succeeded", patient_id="p",
                    model={"parameters": ["knee_left_lower", "knee_right_lower"]}, intervention=intervention(),
                    result=result, error=None, finished_at=None)
    assert any("an earlier analysis of this patient had already found at that operation" in x for x in how_sure(r))
    solved = dataclasses.replace(r, result={**result, "evaluations": [{**ev, "route": "warm"}]})
    assert any("reached by adapting gradually from the planned gait" in x for x in how_sure(solved))
    assert not any("earlier analysis" in x for x in how_sure(solved))


def test_a_measured_gait_not_fitted_is_set_beside_the_model(preop):
    """An uncalibrated patient's latest measured gait: drawn, compared with today's model gait by the
    calibration's own limits, and said first when the model is not this child's gait."""
    from service.reports.content import ReportInput
    from service.reports.page import render_report
    from service.reports.patient_words import unfitted
    from solver.calibration.misfit import Misfit

    from .gait_files import synthetic

    measured = synthetic()
    r = ReportInput(job_id="j", type="preop", state="succeeded", patient_id="p", model=thesis_model(),
                    intervention=None, result={"status": "success"}, error=None, finished_at=None,
                    outcomes={"preop": preop}, measured=measured, measured_not_fitted=True)
    u = unfitted(r)
    assert u is not None and u.largest_rms_deg == pytest.approx(max(Misfit.of(measured).rms_deg(preop).values()))
    assert u.because and all("limit" in w for w in u.because)
    page = render_report(r)
    assert 'id="unfitted"' in page and u.because[0] in html_unescape(page)
    assert 'id="measured-not-fitted"' in page and f"{u.largest_rms_deg:.1f}° RMS" in page
    assert page.index('id="unfitted"') < page.index('id="scope"')
    fitted = dataclasses.replace(r, measured_not_fitted=False)
    assert unfitted(fitted) is None and 'id="unfitted"' not in render_report(fitted)


def test_small_is_judged_by_the_steepest_derivative_of_any_point():
    """At the best treatment swing flexion moves −0.15° per degree, at the plan +0.89°: over a 12° range the
    measure is not small at either point (a surgeon measured 8.3° between the range's ends)."""
    from service.reports.certainty import NEGLIGIBLE, sensitivity_lines
    from service.reports.content import ReportInput

    name = "knee_left_lower"

    def at(d: float, p: float) -> dict:
        return {"p_deg": [p], "nearly_active": 0, "kkt_residual": 1e-15,
                "per_unit": {"knee_flexion_peak_swing_left": {name: d}, "walking_speed": {name: 0.001}}}

    r = ReportInput(job_id="j", type="best_treatment", state="succeeded", patient_id="p",
                    model={"parameters": [name]}, error=None, finished_at=None,
                    intervention={"parameters": [name], "p_nominal_deg": [5.0], "box_deg": [[-2.0, 10.0]]},
                    result={"sensitivity": {"nominal": at(0.89, 5.0), "best": at(-0.15, -2.0)}})
    lines = sensitivity_lines(r)
    assert all(f"swing by {v}°{NEGLIGIBLE}" not in " ".join(lines) for v in ("+0.89", "−0.15")), lines
    assert f"walking speed by +0.001 m/s{NEGLIGIBLE}" in lines[1], lines  # 12 × 0.001 m/s: small everywhere


def test_a_prediction_past_a_fold_is_called_fragile(preop):
    """A prediction whose homotopy continued past the end of its branch (``folds`` in its stored
    result, the step's reason from continuation.py) says so in its verdict, naming where."""
    from service.reports.content import ReportInput
    from service.reports.verdicts import verdict
    from solver.homotopy.continuation import PAST_A_FOLD

    spec = {"parameters": ["knee_left_lower", "knee_right_lower"], "p_nominal": [7.0, 6.5]}

    def said(homotopy: dict) -> str:
        return verdict(ReportInput(job_id="j", type="predict", state="succeeded", patient_id="p",
                                   model={"parameters": spec["parameters"]}, intervention=spec,
                                   result={"homotopy": homotopy}, error=None, finished_at=None,
                                   outcomes={"preop": preop, "nominal": preop}))

    step = {"status": "success", "objective": 0.29, "iterations": 3, "wall_s": 0.1, "halvings": 0}
    smooth = said({"folds": 0, "steps": [{**step, "p_deg": [7.0, 6.5], "reason": "Solve_Succeeded"}]})
    assert "Fragile" not in smooth and smooth.startswith("As planned")
    folded = said({"folds": 1, "steps": [
        {**step, "p_deg": [7.5, 6.25], "reason": "Maximum_Iterations_Exceeded", "status": "failed", "halvings": 4},
        {**step, "p_deg": [7.0, 6.5], "reason": f"{PAST_A_FOLD}: Solve_Succeeded", "halvings": 4}]})
    assert ("Fragile: on the way from today's gait to the plan, the gait the model followed ended before left "
            "knee flexion contracture 7°, right knee flexion contracture 6.5°, and the prediction continues on "
            "another one") in folded, folded


def test_an_angle_the_start_of_cycle_limit_holds_is_marked_not_predicted(preop):
    """The thesis patient's right knee at its initial contact (t = 0) sits where (7.19b) puts it:
    the contracture plus |log ε_pass|/c. The report marks that value and the stance minimum it is
    (§) and says why; the left knee's contact, at T1, is the gait's own. With ε_pass near 1 the
    limit lies at the bound, the optimum degrees inside it: nothing is held."""
    from service.reports.content import ReportInput
    from service.reports.page import render_report
    from solver.clinical.start_limit import held_angles
    from solver.model.patient import PatientModel

    model = PatientModel.from_dict(thesis_model())
    margin = math.degrees(abs(math.log(model.value("eps_pass"))) / model.value("knee_right_c_lower"))
    held = held_angles(preop, model)
    assert set(held) == {"knee_flexion_right"}
    assert held["knee_flexion_right"].angle_deg == pytest.approx(math.degrees(model.value("knee_right_lower"))
                                                                 + margin, abs=0.01)
    r = ReportInput(job_id="j", type="preop", state="succeeded", patient_id="p", model=thesis_model(),
                    intervention=None, result={"status": "success"}, error=None, finished_at=None,
                    outcomes={"preop": preop})
    page = html_unescape(render_report(r))
    rows = re.findall(r'<tr class="measure"><td>([^<]+)<small(.*?)</tr>', page, re.S)
    marked = {words for words, row in rows if "§" in row}
    assert marked == {"knee flexion at initial contact, right (°)", "minimum knee flexion in stance, right (°)",
                      "knee range of motion over the cycle, right (°)"}, marked  # its lower end is the held angle
    bound = math.degrees(model.value("knee_right_lower"))
    note = re.search(r'<p class="note" id="held">(.*?)</p>', page, re.S).group(1)
    assert "not a prediction" in note and f"today (model) {held['knee_flexion_right'].angle_deg:.1f}° = " \
        f"{bound:.1f}° + {margin:.1f}°" in note, note
    # Not judged as changes: beside another outcome the held rows have none, and the headline does not count them.
    both = html_unescape(render_report(dataclasses.replace(r, type="predict", outcomes={"preop": preop,
                                                                                           "nominal": preop})))
    changes = {words: re.findall(r'data-role="nominal">([^<]*)</td>', row)
               for words, row in re.findall(r'<tr class="measure"><td>([^<]+)<small(.*?)</tr>', both, re.S)}
    assert all(changes[w] == ["—"] for w in marked) and all(v == ["unchanged"] for w, v in changes.items()
                                                                if w not in marked), changes
    assert f"of the {len(changes) - len(marked)} clinical measures" in both or "No clinical measure worsens" in both
    theta = list(preop.theta)
    theta[THETA_INDEX["eps_pass"]] = 0.999
    assert held_angles(dataclasses.replace(preop, theta=theta), model) == {}
