"""The report's building blocks on their own: SVG charts, the φ map, signed links, .mot parsing."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from service.reports.links import sign, verify
from service.reports.svg import (
    INK,
    OKABE_ITO,
    PAPER,
    STYLES,
    Band,
    Marker,
    Series,
    Snapshot,
    VLine,
    Walker,
    colour,
    line_chart,
    nice_ticks,
    phi_map,
    stick_animation,
    stick_snapshots,
)
from solver.export.opensim_mot import read_mot


def test_ticks_cover_the_range():
    for lo, hi in [(0, 1), (-13.2, 48.7), (0.804, 0.836), (5, 5)]:
        t = nice_ticks(lo, hi)
        assert t[0] <= lo and t[-1] >= hi and 3 <= len(t) <= 8


def test_line_chart_draws_every_point_and_keeps_a_jump():
    x, y = [0, 50, 50, 100], [1.0, 2.0, -3.0, 1.0]
    svg = line_chart("knee velocity", [Series("worst", x, y, "#d62728")], "gait cycle (%)", "deg/s")
    pts = re.search(r'class="series" data-label="worst" data-n="4" points="([^"]+)"', svg).group(1).split()
    assert len(pts) == 4
    (x1, y1), (x2, y2) = (map(float, pts[1].split(",")), map(float, pts[2].split(",")))
    assert x1 == x2 and y1 < y2  # the jump is a vertical segment, downwards on screen for -3 < 2
    assert "<title>knee velocity</title>" in svg


def test_phi_map_colours_each_cell_by_its_value():
    pts = [(a, b) for a in (0, 5, 10) for b in (0, 5, 10)]
    vals = [a + b for a, b in pts]
    svg = phi_map("phi", ("left", "right"), [(0, 10), (0, 10)], pts, vals,
                  [Marker("plan", (5, 5), "circle", "#fff"), Marker("worst", (10, 10), "cross", "#d62728")],
                  True, "phi")
    cells = re.findall(r'class="cell" data-p="([^"]+)" data-value="([^"]+)"[^>]*fill="(#[0-9a-f]{6})"', svg)
    assert len(cells) == 9
    fill = {p: f for p, _, f in cells}
    assert fill["0,0"] == colour(0.0) and fill["10,10"] == colour(1.0) and fill["5,5"] == colour(0.5)
    assert svg.count('class="marker"') == 2
    # each cell's label: light on dark cells, dark on bright ones, as an inline style (the page's .tk rule
    # sets fill for every tick label and would win over a fill attribute)
    labels = re.findall(r'class="tk" text-anchor="middle" style="fill:(#[0-9a-fA-F]{3,6})">([^<]+)</text>', svg)
    assert {v: f for f, v in labels}["0"] == PAPER and {v: f for f, v in labels}["20"] == INK


def test_stick_animation_has_one_frame_per_sample_and_loops():
    pts = np.random.default_rng(0).normal(size=(12, 6, 2))
    svg = stick_animation([Walker("today", 0.8, pts), Walker("worst case", 1.0, pts)])
    anims = re.findall(r'<animate attributeName="points" dur="([0-9.]+)s" repeatCount="indefinite" '
                       r'calcMode="linear" values="([^"]+)"', svg)
    assert len(anims) == 6 and {d for d, _ in anims} == {"1.500"}  # one shared clock
    assert "0.80 s per cycle" in svg and "1.00 s per cycle" in svg and "walking direction" in svg
    frames = anims[1][1].split(";")
    assert len(frames) == 13 and frames[0] == frames[-1]


def test_signed_links_are_bound_to_job_tenant_key_and_time():
    token, expires = sign("s3cret", "job-1", "clinic-a", 7, 60)
    assert expires > time.time() and verify("s3cret", token, "job-1", "clinic-a") == 7
    assert verify("s3cret", token, "job-2", "clinic-a") is None
    assert verify("s3cret", token, "job-1", "clinic-b") is None
    assert verify("other", token, "job-1", "clinic-a") is None
    head, key, mac = token.split(".")
    assert verify("s3cret", f"{int(head) + 10}.{key}.{mac}", "job-1", "clinic-a") is None
    assert verify("s3cret", f"{head}.8.{mac}", "job-1", "clinic-a") is None  # another key's id: forged
    old, _ = sign("s3cret", "job-1", "clinic-a", 7, -1)
    assert verify("s3cret", old, "job-1", "clinic-a") is None
    assert verify("s3cret", "garbage", "job-1", "clinic-a") is None


def test_mot_reader_names_what_is_wrong():
    with pytest.raises(ValueError, match="endheader"):
        read_mot("name\nversion=1\n")
    with pytest.raises(ValueError, match="columns"):
        read_mot("x\nendheader\ntime\ta\n0\t1\t2\n")


def test_the_range_reads_as_the_surgerys_inaccuracy_or_as_the_treatments_searched():
    """Every page's header and the operation's section: a worst case's box is where the operation
    may land; a best treatment's is where it was searched for."""
    from service.reports.content import ReportInput
    from service.reports.context import context
    from service.reports.patient_words import intervention_rows
    from solver.problems.gait7 import thesis_patient

    spec = {"parameters": ["knee_left_lower", "knee_right_lower"], "p_nominal_deg": [5.0, 5.0],
            "box_deg": [[0.0, 10.0], [0.0, 10.0]], "assessment": "objective"}
    for job_type, words in (("worst_case", "may land anywhere in {box}"),
                            ("predict", "may land anywhere in {box} (not analysed here: a prediction solves the plan "
                                        "alone)"),
                            ("best_treatment", "the best treatment searched for in {box} (how accurately it could be "
                                               "operated is not analysed)")):
        r = ReportInput(job_id="j", type=job_type, state="succeeded", patient_id="p",
                        model=thesis_patient().to_dict(), intervention=spec, result={}, error=None,
                        finished_at=None, outcomes={}, solutions=[])
        assert context(r).procedure.endswith("planned; " + words.format(box="±5° around the plan")), \
            context(r).procedure
        assert [row["range"] for row in intervention_rows(r)] == [words.format(box="[0°, 10°]")] * 2


def test_a_report_names_each_parameter_in_words_and_its_unit():
    """An intervention on strength and a segment length reads in N·m and m, with the registry's
    words, and the angle-only form keeps its degrees."""
    from service.reports.content import ReportInput, box_words
    from service.reports.patient_words import intervention_rows
    from service.reports.verdicts import verdict
    from solver.problems.gait7 import thesis_patient

    model = thesis_patient().with_parameters(("knee_left_tau_max", "thigh_left_length")).to_dict()
    spec = {"parameters": ["knee_left_tau_max", "thigh_left_length"], "p_nominal": [80.0, 0.42],
            "box": [[70.0, 90.0], [0.40, 0.44]], "assessment": "objective"}
    r = ReportInput(job_id="j", type="worst_case", state="succeeded", patient_id="p", model=model,
                    intervention=spec, result={"verdict": "recommended", "phi_worst": 0.4, "phi_preop": 0.5,
                                               "p_worst_deg": [70.0, 0.44]},
                    error=None, finished_at=None, outcomes={}, solutions=[])
    rows = intervention_rows(r)
    assert rows[0]["words"].startswith("left knee strength (maximal active torque") and rows[0]["plan"] == "80 N·m"
    assert rows[1]["lo"] == "0.4 m" and "length of the left thigh" in rows[1]["words"]
    assert box_words(spec) == "±(10 N·m, 0.02 m) around the plan"
    assert "at left knee strength 70 N·m, length of the left thigh 0.44 m" in verdict(r), verdict(r)
    angles = {"p_nominal_deg": [5.0, 5.0], "box_deg": [[0.0, 10.0], [0.0, 10.0]]}
    assert box_words({**angles, "parameters": ["knee_left_lower", "knee_right_lower"]}) == "±5° around the plan"


def test_outcomes_differ_in_dash_as_well_as_colour():
    """A greyscale copy and a red–green-deficient reader keep the outcomes apart."""
    assert {st.colour for st in STYLES.values()} <= set(OKABE_ITO.values())
    model_outcomes = [st for k, st in STYLES.items() if k != "measured"]
    assert len({st.dash for st in model_outcomes}) == len(model_outcomes)
    assert STYLES["preop"].dash and not STYLES["nominal"].dash and STYLES["worst"].dash  # dashed, solid, dotted


def test_a_chart_draws_the_normal_corridor_the_events_and_its_own_legend():
    x = np.linspace(0, 100, 51)
    svg = line_chart("left knee", [Series.styled("today (model)", x, 20 + 0 * x, STYLES["preop"]),
                                   Series.styled("as planned", x, 30 + 0 * x, STYLES["nominal"])],
                     "% of left cycle", "Flex (+) / Ext (−), °",
                     bands=[Band("normal ±1 SD", x, 40 + 0 * x, 5 + 0 * x)],
                     vlines=[VLine(50.0, "today foot off", STYLES["preop"].colour, STYLES["preop"].dash)], legend=True)
    band = re.search(r'<polygon class="band" data-label="normal ±1 SD" points="([^"]+)"', svg).group(1)
    ys = [float(p.split(",")[1]) for p in band.split()]
    assert len(ys) == 2 * 51 and max(ys) - min(ys) > 10  # mean ± SD: an area, not a line
    assert svg.count('class="legend-item"') == 3 and 'stroke-dasharray="6 3"' in svg
    assert re.search(r'class="event" data-label="today foot off" x1="([0-9.]+)" x2="\1"', svg)
    # the y-axis reaches the band's upper edge (45) although no curve goes there
    assert ">45<" in svg or ">50<" in svg


def test_the_phi_map_colour_bar_covers_today_and_markers_stay_off_the_frame():
    pts = [(0.0, 0.0), (10.0, 10.0), (5.0, 5.0)]
    svg = phi_map("phi", ("left", "right"), [(0, 10), (0, 10)], pts, [1.0, 2.0, 1.5],
                  [Marker("worst", (10, 10), "cross", "#000")], False, "phi", reference=("today", 3.0))
    assert 'class="reference" data-value="3"' in svg and ">3<" in svg  # the bar's top is today's 3, not 2
    frame_right = 56 + 360
    cross = re.search(r'<g class="marker" data-label="worst"><path d="M([0-9.]+),([0-9.]+)', svg)
    assert float(cross.group(1)) + 7 < frame_right  # the corner point sits inside the frame


def test_snapshots_show_each_event_on_its_own_ground_line():
    pts = np.random.default_rng(1).normal(size=(4, 6, 2))
    svg = stick_snapshots([Snapshot("today (model)", ("initial contact", "mid-stance", "foot off", "mid-swing"), pts)])
    assert re.findall(r'<g class="frame" data-event="([^"]+)"', svg) == ["initial contact", "mid-stance", "foot off",
                                                                       "mid-swing"]
    assert svg.count(f'stroke="{INK}"/>') >= 4 and "walking direction" in svg  # the ground lines


def test_a_negative_contracture_is_called_hyperextension():
    """−3° of a knee's extension limit is an over-correction: the report says so in words."""
    from service.reports.content import named

    assert named([-3.0, 5.0], ["knee_left_lower", "knee_right_lower"]) == (
        "left knee flexion contracture −3° (3° of hyperextension allowed: an over-correction), right knee flexion "
        "contracture 5°")
    assert "hyperextension" not in named([-3.0], ["hip_left_lower"])


def test_each_value_of_a_pair_beyond_2_sd_carries_its_own_mark():
    """Stance 38.1 / 61.9 against 59 ± 2: the left is beyond 2 SD, the right is not."""
    from service.reports.clinical import _cell
    from solver.clinical.normative import Normal

    c = _cell([38.1, 61.9], Normal(59.0, 2.0), 1)
    assert c.text == "38.1 ‡ / 61.9" and c.flag and c.marked
    one = _cell([38.1], Normal(59.0, 2.0), 1)
    assert one.text == "38.1" and one.flag and not one.marked


def test_a_swing_foot_at_the_floor_is_said_to_be_at_it():
    from service.reports.clinical import _clearance

    c = _clearance([1.4, -0.00001])
    assert c.text == "1.4 / 0.0 (at floor)" and c.flag and c.marked
    assert not _clearance([2.0, 3.1]).flag


def test_a_one_parameter_range_gets_its_outcome_curve():
    """A unilateral operation varies one parameter: the map of Fig. 7.13 becomes a curve over it,
    with today's level and the plan and answer marked; two points alone are not drawn as a line."""
    from service.reports.content import ReportInput, phi_map_svg

    pts = [{"p": [p], "value": 0.18 + 0.005 * (p + 3), "status": "success"} for p in (-3.0, 0.0, 2.5, 5.0, 8.0)]
    spec = {"parameters": ["knee_left_lower"], "p_nominal_deg": [0.0], "box_deg": [[-3.0, 8.0]],
            "assessment": "objective"}
    r = ReportInput(job_id="j", type="sweep", state="succeeded", patient_id="p",
                    model={"parameters": ["knee_left_lower"]}, intervention=spec, error=None, finished_at=None,
                    result={"points": pts, "worst": {"p": [8.0], "value": 0.235}, "phi_preop": 0.307})
    svg = phi_map_svg(r)
    assert svg is not None and 'data-label="solved" data-n="5"' in svg and 'data-label="today"' in svg
    assert "left knee flexion contracture (°)" in svg
    two = ReportInput(**{**r.__dict__, "result": {**r.result, "points": pts[:2]}})
    assert phi_map_svg(two) is None
    # a failed solve's value is stored as null: left out, not a crash
    failed = ReportInput(**{**r.__dict__, "result": {**r.result, "points": [*pts, {"p": [1.0], "value": None,
                                                                                  "status": "failed"}]}})
    assert 'data-label="solved" data-n="5"' in (phi_map_svg(failed) or "")
    ev = [{"p_deg": q["p"], "value": q["value"], "route": "warm"} for q in pts] + [{"p_deg": [1.0], "value": None}]
    wc = ReportInput(**{**r.__dict__, "type": "worst_case", "result": {"evaluations": ev, "p_worst_deg": [8.0],
                                                                        "phi_preop": 0.307}})
    assert 'data-n="5"' in (phi_map_svg(wc) or "")
    from service.reports.page import render_report
    from solver.problems.gait7 import thesis_patient

    model = thesis_patient().with_parameters(("knee_left_lower",)).to_dict()
    few = ReportInput(**{**wc.__dict__, "model": model, "result": {
        **wc.result, "evaluations": ev[:2], "verdict": "recommended", "phi_worst": 0.2, "starts": []}})
    assert phi_map_svg(few) is None and 'id="phi-curve-missing"' in render_report(few)
    assert 'id="phi-curve-missing"' not in render_report(ReportInput(**{**few.__dict__, "result": {
        **few.result, "evaluations": ev}}))


def test_the_verdicts_clinical_line_names_worsening_and_over_correction(monkeypatch):
    from service.reports import clinical as cl
    from solver.clinical.measures import Change

    def rows(changes: dict[str, Change]) -> list[cl.MeasureRow]:
        values = {"preop": cl.Cell("22.0"), "nominal": cl.Cell("2.9")}
        return [cl.MeasureRow(f"{m}_left", f"{m} (°)", m, "left", "5", "5°", "toward normal", values, {"nominal": ch})
                for m, ch in changes.items()]

    c = cl.Clinical(pictures={"preop": None, "nominal": None})  # type: ignore[dict-item]
    for changes, words in (
        ({"knee flexion at initial contact": Change.worsens, "hip flexion minimum": Change.improves},
         "But as planned, 1 of the 2 clinical measures worsens against today's model gait (knee flexion at "
         "initial contact left 22.0 → 2.9°) and 1 improves."),
        ({"hip flexion minimum": Change.moves_past_normal, "knee range": Change.improves},
         "But as planned, none of the 2 clinical measures worsens, but 1 moves past normal, an over-correction "
         "(hip flexion minimum left 22.0 → 2.9°), and 1 improves."),
        ({"knee range": Change.improves},
         "No clinical measure worsens by more than its threshold against today's model gait (as planned: "
         "1 improves)."),
    ):
        monkeypatch.setattr(cl, "measure_rows", lambda _c, ch=changes: rows(ch))
        assert cl.clinical_headline(c, "predict") == words


def test_a_calibrated_bound_is_not_called_the_childs_and_a_poor_fit_is_said_first():
    """After a calibration the model's bound is the fit's value, printed beside the exam's; a
    calibration saved despite a poor fit is said above everything the report predicts."""
    import json

    from service.job_request import CalibratedTo
    from service.reports.content import ReportInput
    from service.reports.page import render_report
    from service.reports.patient_words import intervention_rows
    from solver.model.anthropometry import patient_from_exam
    from solver.model.exam import Exam

    exam = json.loads(open("examples/child_exam.json").read())
    model = patient_from_exam(Exam.parse(exam)).with_parameters(("knee_left_lower",)).to_dict()
    model["joints"]["knee_left"]["lower_deg"] = 29.0
    spec = {"parameters": ["knee_left_lower"], "p_nominal": [5.0], "box": [[0.0, 12.0]], "assessment": "objective"}
    cal = CalibratedTo(job_id="cal-1", gait={}, rms_deg={"hip_left": 3.1, "knee_left": 16.4}, poor_fit=True,
                       poor_fit_threshold_deg=5.0, poor_fit_because=["knee left 16.4° RMS (limit 5°)"],
                       fitted=["knee_left_lower"])
    r = ReportInput(job_id="j", type="predict", state="running", patient_id="p", model=model, intervention=spec,
                    result=None, error=None, finished_at=None, exam=exam, calibrated_to=cal)
    today = intervention_rows(r)[0]["today"]
    assert today.startswith("29° in the calibrated model (the exam's: 15°"), today
    page = render_report(r)
    assert 'id="poor-fit"' in page and "knee left 16.4° RMS (limit 5°)" in page and "not this child's gait" in page
    assert page.index('id="poor-fit"') < page.index('id="scope"')
    assert 'id="calibration-overridden"' in page and "does not depend on the measured gait" in page
    assert "(the model's values, not measurements): left knee flexion contracture 29° (exam: 15°)." in page
    good = CalibratedTo(job_id="c", gait={}, rms_deg={"knee_left": 2.0})
    honest = ReportInput(**{**r.__dict__, "calibrated_to": good})
    assert 'id="poor-fit"' not in render_report(honest)
    assert 'id="calibration-overridden"' not in render_report(honest)  # it fitted nothing the plan sets
    other = CalibratedTo(job_id="c", gait={}, rms_deg={"knee_left": 2.0}, fitted=["duration_weight"])
    assert intervention_rows(ReportInput(**{**r.__dict__, "calibrated_to": other}))[0]["today"] == "29°"  # not fitted
    model["joints"]["knee_left"]["lower_deg"] = 15.0
    assert intervention_rows(ReportInput(**{**r.__dict__, "model": model}))[0]["today"] == "15°"


def test_the_verdicts_clinical_line_names_new_toe_drag_and_a_calm_plan(monkeypatch):
    """A swing foot that reaches the floor only after the operation is a headline worsening; an outcome
    with nothing worse is still named when another has worsenings."""
    from types import SimpleNamespace

    from service.reports import clinical as cl
    from solver.clinical.measures import Change

    def picture(left_m: float, right_m: float) -> SimpleNamespace:
        return SimpleNamespace(timing=SimpleNamespace(swing_clearance_m={"left": left_m, "right": right_m}))

    c = cl.Clinical(pictures={"preop": picture(0.038, 0.024), "nominal": picture(0.030, 0.020),  # type: ignore[dict-item]
                              "worst": picture(0.0, 0.021)})
    values = {"preop": cl.Cell("22.0"), "nominal": cl.Cell("12.0"), "worst": cl.Cell("15.0")}
    row = cl.MeasureRow("knee_range_left", "knee range (°)", "knee range", "left", "5", "5°", "toward normal", values,
                        {"nominal": Change.improves, "worst": Change.unchanged})
    monkeypatch.setattr(cl, "measure_rows", lambda _c: [row])
    assert cl.clinical_headline(c, "worst_case") == (
        "As planned: 1 improves, none worsens. But worst case, none of the 1 clinical measures worsens and none "
        "improves; the left swing foot now at the floor in mid swing, a trip risk (lowest height left 3.8 → 0.0 cm).")


def test_a_worst_case_not_recommended_says_whether_the_plan_itself_improves_on_today():
    from service.reports.content import ReportInput
    from service.reports.verdicts import verdict

    spec = {"parameters": ["knee_left_lower"], "p_nominal": [15.0], "box": [[10.0, 20.0]], "assessment": "objective"}
    res = {"verdict": "not recommended", "phi_worst": 0.45, "phi_preop": 0.365, "phi_nominal": 0.41,
           "p_worst_deg": [20.0], "starts": []}
    r = ReportInput(job_id="j", type="worst_case", state="succeeded", patient_id="p",
                    model={"parameters": ["knee_left_lower"]}, intervention=spec, result=res, error=None,
                    finished_at=None)
    assert "; even as planned (φ = 0.41) it is not better than today's." in verdict(r), verdict(r)
    r.result = {**res, "phi_nominal": 0.30}
    assert "; as planned (φ = 0.3) it is better." in verdict(r), verdict(r)
    slower = {**spec, "assessment": "walking_speed"}  # lower is worse
    r = ReportInput(**{**r.__dict__, "intervention": slower, "result": {**res, "phi_preop": 0.7, "phi_nominal": 0.65,
                                                                        "phi_worst": 0.6}})
    assert "even as planned (walking speed = 0.65 m/s) it is not better" in verdict(r), verdict(r)


def test_a_best_treatment_beside_a_jump_of_phi_is_called_fragile_in_the_verdict():
    from service.reports.content import ReportInput
    from service.reports.verdicts import verdict

    spec = {"parameters": ["knee_right_lower"], "p_nominal": [-2.5], "box": [[-10.0, 5.0]], "assessment": "objective"}
    jump = ("φ(g(p)) jumps from 0.2782 at the answer to 0.3684 at knee_right_lower = −3.47°, within 2 % of the "
            "range: the model has more than one gait there")
    res = {"verdict": "best treatment", "phi_best": 0.2782, "phi_preop": 0.31, "phi_nominal": 0.29, "margin": 0.03,
           "p_best_deg": [-3.4635], "starts": [], "jump_near_answer": jump}
    r = ReportInput(job_id="j", type="best_treatment", state="succeeded", patient_id="p",
                    model={"parameters": ["knee_right_lower"]}, intervention=spec, result=res, error=None,
                    finished_at=None)
    assert f"Fragile: {jump}." in verdict(r), verdict(r)
    r.result = {**res, "jump_near_answer": ""}
    assert "Fragile" not in verdict(r)
