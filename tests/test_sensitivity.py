"""Exact sensitivities of g(p) (solver/ocp/sensitivity.py) against central finite differences
of re-solved gaits, and the gradient-based upper level against BOBYQA on the thesis's box and on
one it never prints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.bilevel.assessment import assessment_for
from solver.bilevel.box import Box
from solver.bilevel.gradient import Method, consistent
from solver.problems.gait7 import OMEGA_DEG, P_NOM_DEG

from .service_helpers import rad


def box_from_deg(box_deg: tuple[tuple[float, float], ...]) -> Box:
    """Ω_p from ((lo, hi), …) in degrees."""
    return Box(rad(*(lo for lo, _ in box_deg)), rad(*(hi for _, hi in box_deg)))

OMEGA = Box(rad(*(lo for lo, _ in OMEGA_DEG)), rad(*(hi for _, hi in OMEGA_DEG)))


def test_a_kink_shows_as_gradients_that_disagree_with_the_values():
    """|p| has gradient ∓1 either side of 0: a step across it changes the value by 0, the
    gradients predict 0 too — but a step from −1 to 2 changes it by 1 where they predict 0."""
    smooth = [(np.array([x]), x * x, np.array([2 * x])) for x in (0.0, 0.5, 1.5)]
    assert consistent(smooth) == (True, "")
    kink = [(np.array([-1.0]), 1.0, np.array([-1.0])), (np.array([2.0]), 2.0, np.array([1.0]))]
    ok, why = consistent(kink)
    assert not ok and "not smooth" in why
    assert [m.value for m in Method] == ["auto", "gradient", "bobyqa"]


def test_steps_at_the_noise_of_the_lower_level_are_not_a_kink():
    """Near an interior optimum (φ ≈ 0.2) a step changes φ by 3e-6 where its gradients predict 1e-6:
    the solves' noise, not a kink. The same ratio at 3e-4 against 1e-4 is one."""
    def step(pred: float, actual: float) -> list[tuple[np.ndarray, float, np.ndarray]]:
        return [(np.array([0.0]), 0.2, np.array([pred])), (np.array([1.0]), 0.2 + actual, np.array([pred]))]

    assert consistent(step(1e-6, 3e-6)) == (True, "")
    ok, why = consistent(step(1e-4, 3e-4))
    assert not ok and "not smooth" in why


def test_every_method_label_has_the_reports_words():
    """Including the joined labels that results stored before ``UpperLevel`` carry."""
    from service.reports.certainty import METHOD_WORDS, method_words
    from solver.summaries import UpperLevel

    assert set(METHOD_WORDS) == set(UpperLevel)
    assert method_words("gradient, gradient, then bobyqa") == METHOD_WORDS[UpperLevel.gradient_then_bobyqa]


# -- against re-solved gaits (slow) -----------------------------------------------------------


@pytest.fixture(scope="module")
def point(ocp, preop):
    """g(p) at (8°, 6°), an asymmetric point inside Ω_p, reached by homotopy from g(p_pre)."""
    from solver.homotopy.patient_gait import gait_at

    sol = gait_at(ocp, rad(8.0, 6.0), preop=preop).nominal
    assert sol.success, sol.reason
    return sol


@pytest.mark.slow
def test_the_objectives_gradient_is_the_envelope_of_resolved_gaits(ocp, point):
    """dφ*/dp = ∂L/∂p at (w*, λ*) against central differences of re-solved φ(g(p ± h))."""
    from solver.ocp.sensitivity import objective_gradient

    exact = objective_gradient(ocp, point)
    h = math.radians(0.1)
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        plus, minus = (ocp.solve(tuple(np.array(point.p) + s * e), point) for s in (1, -1))
        assert plus.success and minus.success
        fd = (plus.objective - minus.objective) / (2 * h)
        assert exact[i] == pytest.approx(fd, rel=2e-4), (i, exact[i], fd)
    assert exact[0] > 0 and exact[1] > 0  # a larger residual contracture costs more


@pytest.mark.slow
def test_the_solutions_sensitivity_matches_resolved_gaits(ocp, point):
    """dw*/dp from the primal-dual system, and the derivatives of assessments and clinical
    measures along it, against central differences of re-solved gaits (h = 0.05°)."""
    from solver.clinical.assess import measure_values, speed_group
    from solver.ocp.sensitivity import sensitivity

    s = sensitivity(ocp, point)
    assert s.residual < 1e-8
    values = measure_values(ocp.model, speed_group(point, ocp.model))
    speed, crouch = (assessment_for(ocp.model, a) for a in ("walking_speed", "mean_stance_knee_flexion"))

    def measured(sol):
        return values(sol) | {"speed": speed.value(sol), "crouch": crouch.value(sol)}

    exact = s.of_many(ocp, point, measured)
    h = math.radians(0.05)
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        plus, minus = (ocp.solve(tuple(np.array(point.p) + sg * e), point) for sg in (1, -1))
        dw = (np.array(plus.w) - np.array(minus.w)) / (2 * h)
        # 10 %: the linearisation at IPOPT's final barrier point against re-solves at theirs, each a
        # warm start of 2–4 iterations. About 20 inequalities are nearly active here, and the difference
        # quotient itself moves by that much with h (measured: peak right knee flexion 13.5–15.9 per rad
        # for h from 0.02° to 0.2°). A wrong term, sign or unit is far larger.
        assert np.linalg.norm(s.dw[:, i] - dw) < 0.10 * np.linalg.norm(dw), i
        mp, mm = measured(plus), measured(minus)
        for key in ("speed", "crouch", "cadence_steps_min", "knee_flexion_peak_swing_left",
                    "knee_flexion_peak_swing_right", "knee_range_of_motion_left"):
            fd = (mp[key] - mm[key]) / (2 * h)
            assert exact[key][i] == pytest.approx(fd, rel=0.10, abs=1e-3 * max(abs(fd), 1.0)), (key, i)


@pytest.mark.slow
def test_the_summary_gives_dphi_of_the_analysis_assessment(ocp, point):
    """``summarise``'s ``phi`` is the derivative of the assessment the analysis asks about — here
    the stance knee's crouch, against central differences of re-solved gaits — and the
    objective's own when it asks about the objective."""
    from solver.ocp.sensitivity import summarise

    crouch = assessment_for(ocp.model, "mean_stance_knee_flexion")
    s, plain = summarise(ocp, point, None, crouch.value), summarise(ocp, point)
    assert plain["phi"] == plain["per_unit"]["objective"] == s["per_unit"]["objective"]
    h = math.radians(0.05)
    for i, name in enumerate(ocp.model.parameters):
        e = np.zeros(2)
        e[i] = h
        plus, minus = (ocp.solve(tuple(np.array(point.p) + sg * e), point) for sg in (1, -1))
        fd_per_degree = (crouch.value(plus) - crouch.value(minus)) / (2 * h) * math.radians(1.0)
        assert s["phi"][name] == pytest.approx(fd_per_degree, rel=0.10), name
        assert abs(s["phi"][name] - s["per_unit"]["objective"][name]) > 0.1 * abs(s["phi"][name])


@pytest.mark.slow
def test_the_tangent_predicts_the_next_homotopy_step(ocp, preop):
    """The homotopy's first predictor w* + dw*/dp·Δp lies ten times nearer g(p + Δp), re-solved,
    than g(p) itself (a wrong sign or term is farther than g(p)); and the homotopy step from it
    converges to the same gait. At a regular point of the branch: (7°, 5°), Δp = (1°, −0.5°)
    (measured 24.6×; 11–19× in three other directions). Not at ``point``: from today's g(p_pre)
    (docs/patients.md) the branch at (8°, 6°) ends near (7.55°, 6.22°), where a linearisation
    predicts poorly by nature (1.2–6× in four directions, docs/sensitivity.md)."""
    from solver.homotopy.continuation import homotopy
    from solver.homotopy.patient_gait import gait_at
    from solver.ocp.sensitivity import tangent

    point = gait_at(ocp, rad(7.0, 5.0), preop=preop).nominal
    assert point.success, point.reason
    target = tuple(np.array(point.p) + np.array(rad(1.0, -0.5)))
    guess = tangent(ocp, point, target)
    solved = ocp.solve(target, point)
    assert solved.success, solved.reason
    w, far, near = (np.array(v) for v in (solved.w, point.w, guess.w))
    assert np.linalg.norm(near - w) < 0.1 * np.linalg.norm(far - w)
    assert np.all(near >= ocp.lbw) and np.all(near <= ocp.ubw)
    h = homotopy(ocp, point, target, 1)
    assert h.status == "success" and h.final.objective == pytest.approx(solved.objective, rel=1e-6)


@pytest.mark.slow
def test_sensitivities_at_the_edge_of_a_parameters_range(ocp, preop):
    """At knee damping 0.01 s/rad, half its homotopy step above its range's end 0: the exact
    derivatives of φ and of walking speed against central differences of re-solved gaits
    (before, dθ/dp was a difference of ±one homotopy step and failed there: "must be between 0
    and 1 s/rad, got -0.01")."""
    from solver.ocp.gait_ocp import GaitOCP
    from solver.ocp.sensitivity import sensitivity

    d = GaitOCP(ocp.model.with_parameters(("knee_left_damping",)))
    sol = d.solve((0.01,), preop)
    assert sol.success, sol.reason
    s = sensitivity(d, sol)
    speed = assessment_for(d.model, "walking_speed")
    h = 0.0025
    plus, minus = (d.solve((0.01 + sg * h,), sol) for sg in (1, -1))
    assert plus.success and minus.success
    # measured: φ −0.2182 exact against −0.2177, speed 0.1256 against 0.1254 per s/rad
    assert s.objective[0] == pytest.approx((plus.objective - minus.objective) / (2 * h), rel=1e-2)
    assert s.of(d, sol, speed.value)[0] == pytest.approx((speed.value(plus) - speed.value(minus)) / (2 * h), rel=1e-2)


@pytest.fixture(scope="module")
def both_methods(ocp, preop):
    """Section 7.2.5 by each upper level, from the same g(p_pre)."""
    from solver.bilevel.worst_case import analyse

    return {m: analyse(ocp, OMEGA, "worst_case", rad(*P_NOM_DEG), preop=preop, method=m)
            for m in ("gradient", "bobyqa")}


@pytest.mark.slow
def test_the_gradient_method_finds_bobyqas_worst_case_in_fewer_solves(both_methods):
    g, b = both_methods["gradient"], both_methods["bobyqa"]
    assert g.status == b.status == "success", (g.reason, b.reason)
    assert g.search.method == "gradient" and b.search.method == "bobyqa"
    assert g.p_result_deg == pytest.approx(b.p_result_deg, abs=0.5)
    assert g.phi_result == pytest.approx(b.phi_result, rel=1e-3)
    gs, bs = g.summary(), b.summary()
    solves = (gs["lower_level_solves"], bs["lower_level_solves"])
    assert solves[0] <= 8 < solves[1], solves
    assert all(e["gradient_per_unit"] is not None for e in gs["evaluations"])
    assert all(e["gradient_per_unit"] is None for e in bs["evaluations"])


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "box_deg", "nominal_deg"), [
    ("worst_case", ((2.0, 12.0), (0.0, 6.0)), (7.0, 3.0)),
    ("best_treatment", ((0.0, 10.0), (0.0, 10.0)), None),
])
def test_the_methods_agree_on_boxes_the_thesis_never_prints(ocp, preop, kind, box_deg, nominal_deg):
    from solver.bilevel.worst_case import analyse

    box = box_from_deg(box_deg)
    nominal = rad(*nominal_deg) if nominal_deg else None
    g, b = (analyse(ocp, box, kind, nominal, preop=preop, method=m) for m in ("gradient", "bobyqa"))
    assert g.status == b.status == "success", (g.reason, b.reason)
    assert g.p_result_deg == pytest.approx(b.p_result_deg, abs=0.5)
    assert g.phi_result == pytest.approx(b.phi_result, rel=1e-3)
    assert g.summary()["lower_level_solves"] < b.summary()["lower_level_solves"]


@pytest.mark.slow
def test_auto_keeps_the_gradient_where_a_long_first_step_is_smooth():
    """The example child's best left knee on [−20°, 10°] from −5°: the first step crosses the
    box, and on it the trapezoid misses by more than its tolerance although φ is smooth (its
    curvature halves within 2°). Halving the step tells the two apart: 'auto' keeps the gradient,
    ends where BOBYQA does, and solves no more gaits than BOBYQA (before: 'gradient, then bobyqa',
    29 solves against 14)."""
    import json
    from pathlib import Path

    from solver.bilevel.worst_case import analyse
    from solver.model.anthropometry import patient_from_exam
    from solver.model.exam import Exam
    from solver.ocp.gait_ocp import GaitOCP

    exam = Exam(**json.loads((Path(__file__).parent.parent / "examples" / "child_exam.json").read_text()))
    child = GaitOCP(patient_from_exam(exam).with_parameters(("knee_left_lower",)))
    box = box_from_deg(((-20.0, 10.0),))
    a = analyse(child, box, "best_treatment", None, method="auto")
    b = analyse(child, box, "best_treatment", None, preop=a.preop, method="bobyqa")
    assert a.status == b.status == "success", (a.reason, b.reason)
    sa, sb = a.summary(), b.summary()
    assert sa["method"] == "gradient", sa["starts"][0]["method_note"]
    assert a.p_result_deg == pytest.approx(b.p_result_deg, abs=0.5)
    assert a.phi_result == pytest.approx(b.phi_result, rel=1e-3)
    assert sa["lower_level_solves"] <= sb["lower_level_solves"]


@pytest.mark.slow
def test_the_gradients_long_warm_step_stays_on_the_branch_the_homotopy_follows():
    """A 14-year-old's right knee, worst case on [−8°, 0°] from −4°: the gradient's first step is
    one 4° warm solve. From g(−4°) itself it settled on another local gait (φ 0.245912, 0.25 %
    below the branch, and a false 'not smooth'); from its tangent predictor it reaches the gait a
    fine homotopy reaches, and BOBYQA's."""
    import math

    from solver.bilevel.worst_case import analyse
    from solver.homotopy.continuation import homotopy
    from solver.homotopy.patient_gait import gait_at
    from solver.model.anthropometry import exam_for, patient_from_exam
    from solver.ocp.gait_ocp import GaitOCP

    exam = exam_for(48.0, 1.58, (6.0, 18.0), age_years=14.0, name="14 y")
    child = GaitOCP(patient_from_exam(exam).with_parameters(("knee_right_lower",)))
    g = analyse(child, box_from_deg(((-8.0, 0.0),)), "worst_case", (math.radians(-4.0),), method="gradient")
    assert g.status == "success", g.reason
    assert g.summary()["method"] == "gradient" and not g.summary()["starts"][0]["method_note"]
    assert g.p_result_deg == pytest.approx([0.0], abs=0.01)
    nominal = gait_at(child, (math.radians(-4.0),), preop=g.preop).nominal
    fine = homotopy(child, nominal, (0.0,), 8)
    assert fine.status == "success", fine.reason
    assert g.phi_result == pytest.approx(fine.final.objective, rel=1e-5)


@pytest.mark.slow
def test_the_pre_operative_gait_in_the_box_answers_its_own_point_and_starts_no_other():
    """An 11-year-old (knees 12°/3°): the worst peak knee torque on [0°, 12°] × [0°, 6°] from
    (6°, 3°). g(p_pre) = (12°, 3°) lies in the box, nearer the gradient's first step than p_nom:
    warm-started from it, the step followed the pre-operative branch (φ 22.98 at (12°, 6°), no
    note), and BOBYQA ran to its evaluation limit at 24.17. From g(p_nom)'s branch both reach the
    corner's 24.61, the gait a fine homotopy from g(p_nom) reaches."""
    import math

    from solver.bilevel.worst_case import analyse
    from solver.homotopy.continuation import homotopy
    from solver.model.anthropometry import exam_for, patient_from_exam
    from solver.ocp.gait_ocp import GaitOCP

    child = GaitOCP(patient_from_exam(exam_for(36.0, 1.42, (12.0, 3.0), age_years=11.0, name="11 y")))
    box = box_from_deg(((0.0, 12.0), (0.0, 6.0)))
    runs = {m: analyse(child, box, "worst_case", rad(6.0, 3.0), "peak_knee_torque", method=m)
            for m in ("gradient", "bobyqa")}
    for m, r in runs.items():
        assert r.status == "success" and not r.summary()["starts"][0]["method_note"], (m, r.reason)
        assert r.p_result_deg == pytest.approx([12.0, 6.0], abs=0.5), m
    g, b = runs["gradient"], runs["bobyqa"]
    assert g.phi_result == pytest.approx(b.phi_result, rel=1e-3)
    assert g.summary()["lower_level_solves"] <= 8 < b.summary()["lower_level_solves"]
    fine = homotopy(child, g.nominal, rad(12.0, 6.0), 12)
    assert fine.status == "success", fine.reason
    a = assessment_for(child.model, "peak_knee_torque")
    assert g.phi_result == pytest.approx(a.value(fine.final), rel=1e-3) and math.isfinite(g.phi_result)


NOT_SMOOTH_CANDIDATES = [
    (((2.0, 12.0), (0.0, 6.0)), (7.0, 3.0)),
    (((0.0, 10.0), (0.0, 10.0)), (5.0, 5.0)),
]
"""(Ω_p in degrees, p_nom) where the peak knee torque was seen not smooth along the gradient's
path. Which one is depends on the pre-operative gait the cold start reached (its local minimum)
and on the transcription, so the test takes the first where 'auto' falls back."""


@pytest.mark.slow
def test_auto_continues_with_bobyqa_where_the_assessment_is_not_smooth(ocp, preop):
    """The peak knee torque is a maximum over the cycle: where its gradient predicts a change
    between two evaluations that the values do not show, 'auto' says so and continues with BOBYQA,
    and ends where BOBYQA alone does (p within 0.5°, φ within 0.1 %)."""
    from solver.bilevel.worst_case import analyse

    for box_deg, nominal_deg in NOT_SMOOTH_CANDIDATES:
        box = box_from_deg(box_deg)
        a = analyse(ocp, box, "worst_case", rad(*nominal_deg), "peak_knee_torque", preop=preop, method="auto")
        assert a.status == "success", a.reason
        if a.summary()["method"] != "gradient":
            break
    else:
        pytest.fail("'auto' found the peak knee torque smooth on every candidate box")
    b = analyse(ocp, box, "worst_case", rad(*nominal_deg), "peak_knee_torque", preop=preop, method="bobyqa")
    assert b.status == "success", b.reason
    s = a.summary()
    assert s["method"] == "gradient, then bobyqa"
    assert "not smooth" in s["starts"][0]["method_note"]
    assert "from knee_left_lower = " in s["starts"][0]["method_note"]  # where, in degrees
    assert a.p_result_deg == pytest.approx(b.p_result_deg, abs=0.5)
    assert a.phi_result == pytest.approx(b.phi_result, rel=1e-3)


@pytest.mark.slow
def test_sensitivities_at_the_plan_and_the_worst_case(ocp, both_methods):
    """In each parameter's unit: a degree more of residual contracture costs φ and raises the
    knee's flexion at initial contact on its own side by about a degree (the knee rests at its bound)."""
    from solver.bilevel.worst_case import analysis_sensitivity

    out = analysis_sensitivity(ocp, both_methods["gradient"])
    sens = out["sensitivity"]
    assert set(sens) == {"nominal", "worst"} and "sensitivity_errors" not in out
    from solver.bilevel.assessment import ASSESSMENT_NAMES

    assert all(set(ASSESSMENT_NAMES) <= set(s["per_unit"]) for s in sens.values())
    assert all(s["per_unit"]["objective"] == s["phi"] for s in sens.values())
    for role in sens:
        per = sens[role]["per_unit"]
        assert per["objective"]["knee_left_lower"] > 0 and per["objective"]["knee_right_lower"] > 0
        assert per["knee_flexion_at_initial_contact_left"]["knee_left_lower"] == pytest.approx(1.0, abs=0.1)
        assert per["knee_flexion_at_initial_contact_right"]["knee_right_lower"] == pytest.approx(1.0, abs=0.1)
    # the objective's gradient at the worst case is the one the search evaluated there
    g = both_methods["gradient"].summary()
    there = next(e for e in g["evaluations"] if e["p_deg"] == g["p_worst_deg"])
    assert sens["worst"]["per_unit"]["objective"] == pytest.approx(there["gradient_per_unit"], rel=1e-9)


@pytest.mark.slow
def test_a_sensitivity_that_raises_leaves_the_answer_and_says_why(ocp, both_methods, monkeypatch):
    """A CasADi evaluation error in the sensitivities at the worst case (injected): the plan's are
    still there, the worst case's reason is recorded, and the analysis's answer is untouched."""
    from solver.bilevel import worst_case

    res = both_methods["gradient"]
    real = worst_case.summarise

    def failing(o, sol, *args):
        if sol is res.result:
            raise RuntimeError("Error in Function::call for 'cross': NaN detected")
        return real(o, sol, *args)

    monkeypatch.setattr(worst_case, "summarise", failing)
    out = worst_case.analysis_sensitivity(ocp, res)
    assert set(out["sensitivity"]) == {"nominal"}
    assert out["sensitivity_errors"] == {"worst": "RuntimeError: Error in Function::call for 'cross': NaN detected"}
    assert res.status == "success" and res.summary()["p_worst_deg"] == pytest.approx([10.0, 10.0], abs=1e-6)
