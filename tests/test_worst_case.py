"""Worst case (7.33), best treatment, sweep and classical approach for the thesis patient."""

import math

import pytest

from solver.bilevel.assessment import ASSESSMENT_NAMES, assessment_for
from solver.bilevel.box import Box, parse_box_deg
from solver.bilevel.starts import join_starts, n_starts, start_points
from solver.bilevel.worst_case import best_treatment_start, validate_analysis
from solver.cli import main
from solver.problems.gait7 import OMEGA_DEG, P_NOM_DEG, TABLE_7_6

from .service_helpers import rad

OMEGA = Box(rad(*(lo for lo, _ in OMEGA_DEG)), rad(*(hi for _, hi in OMEGA_DEG)))
P_NOM = rad(*P_NOM_DEG)


# -- input checks (fast) -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("box", "nominal", "assessment", "field"),
    [
        ("0:10,0:10", (5.0, 5.0), "gait_symmetry", "assessment"),
        ("0:10,0:10", (12.0, 5.0), "objective", "nominal_deg"),
        ("0:10", (5.0, 5.0), "objective", "box_deg"),
        ("0:10,0:130", (5.0, 5.0), "objective", "box_deg"),
        ("-200:10,0:10", (5.0, 5.0), "objective", "box_deg"),
    ],
)
def test_bad_analyses_name_the_field(patient, box, nominal, assessment, field):
    with pytest.raises(ValueError, match=field):
        validate_analysis(patient, parse_box_deg(box), "worst_case", rad(*nominal), assessment)


@pytest.mark.parametrize(("text", "field"), [("10:0,0:10", "inverted"), ("0-10,0:10", "box_deg"), ("", "box_deg"),
                                             ("nan:1,0:1", "finite")])
def test_bad_boxes(text, field):
    with pytest.raises(ValueError, match=field):
        parse_box_deg(text)


def test_box_grid_walks_neighbour_to_neighbour():
    g = Box((0.0, 0.0), (1.0, 1.0)).grid(3)
    assert len(g) == 9 and len(set(g)) == 9
    assert all(max(abs(a - b) for a, b in zip(p, q, strict=True)) <= 0.5 for p, q in zip(g, g[1:], strict=False))


def test_start_points_put_the_plan_first():
    s = start_points(OMEGA, P_NOM, 3)
    assert s[0] == P_NOM and len(s) == 3 and s[1] == (0.0, 0.0)
    assert len(start_points(OMEGA, P_NOM, "corners")) == 5
    assert len(start_points(OMEGA, OMEGA.centre(), "centre")) == 1
    with pytest.raises(ValueError, match="starts"):
        start_points(OMEGA, P_NOM, "everywhere")


def test_a_best_treatment_starts_at_the_plan_where_the_plan_is_in_its_box():
    box = Box(lower=rad(-3.0), upper=rad(8.0))
    assert best_treatment_start(box, (0.0,)) == (0.0,)  # the plan, not the centre 2.5°
    assert best_treatment_start(box, rad(20.0)) == pytest.approx(rad(2.5))
    assert best_treatment_start(box, None) == pytest.approx(rad(2.5))


def test_only_the_plans_own_approach_is_left_out_of_the_warm_starts():
    """The homotopy's steps p_pre + i/n (p_nom − p_pre), 0 < i < n, lie on the approach; its ends,
    other points and another plan's approach do not."""
    from solver.bilevel.worst_case import _on_approach

    pre, nom = rad(20.0, 20.0), rad(5.0, 5.0)
    steps = [tuple(a + i / 4 * (b - a) for a, b in zip(pre, nom, strict=True)) for i in range(5)]
    assert [_on_approach(p, pre, nom) for p in steps] == [False, True, True, True, False]
    assert not _on_approach(rad(12.0, 13.0), pre, nom) and not _on_approach(rad(10.0, 10.0), pre, rad(5.0, 8.0))
    assert not _on_approach(rad(0.0, 0.0), pre, nom)  # beyond the plan, on the same line


def test_what_the_api_counts_the_worker_can_start():
    """One parser: every ``starts`` the API counts (``n_starts``, its limit check) the worker can
    build, no more points than counted; every one it refuses, the worker refuses too."""
    for spec in (1, 3, "5", 6, "corners", "centre", "grid:2", "grid:3"):
        pts = start_points(OMEGA, P_NOM, spec)
        assert pts[0] == P_NOM and 1 <= len(pts) <= n_starts(OMEGA.dim, spec), spec
    assert len(start_points(OMEGA, P_NOM, "grid:3")) == 9  # p_nom is the grid's centre
    for bad in ("grid:1", "grid:0", "grid:x", "grid:²", 0, "0", "everywhere", 7, 100,  # 2 + 2² = 6 points
                "grid:32", "grid:1000000"):  # 32² > 1000
        with pytest.raises(ValueError, match="^starts: "):
            n_starts(OMEGA.dim, bad)
        with pytest.raises(ValueError, match="^starts: "):
            start_points(OMEGA, P_NOM, bad)


def test_every_assessment_states_its_direction(patient):
    for name in ASSESSMENT_NAMES:
        d = assessment_for(patient, name).describe()
        assert d["worse"] in ("higher", "lower") and d["unit"]
    assert assessment_for(patient, "walking_speed").describe()["worse"] == "lower"


def test_cli_rejects_a_box_outside_the_joint_range_before_building(capsys):
    code = main(["worst-case", "examples/crouch_patient.json", "--nominal-deg", "5,5", "--box-deg", "0:10,0:200"])
    assert code == 2 and "--box-deg.knee_right_lower" in capsys.readouterr().err


def test_cli_rejects_more_starts_than_the_box_has_points_before_building(capsys):
    code = main(["worst-case", "examples/crouch_patient.json", "--nominal-deg", "5,5", "--box-deg", "0:10,0:10",
                 "--starts", "7"])
    assert code == 2 and "starts: 7 asked, but a box of 2 parameters has 6 points" in capsys.readouterr().err


# -- the thesis's analysis (slow) -----------------------------------------------------------------


@pytest.fixture(scope="module")
def thesis_worst(ocp, preop):
    from solver.bilevel.worst_case import analyse

    return analyse(ocp, OMEGA, "worst_case", P_NOM, preop=preop)


@pytest.mark.slow
def test_section_7_2_5_worst_case(thesis_worst, ocp, preop):
    r = thesis_worst
    assert r.status == "success", r.reason
    # p* = (π/18, π/18): the upper corner of Ω_p.
    assert r.p_result_deg == pytest.approx([10.0, 10.0], abs=0.05)
    # φ(g(p*)) as Table 7.6's row (0.3375), and the value the homotopy 20° → 10° reaches. The
    # two paths to 10° (via 5° and BOBYQA, or straight from 20°) end on local solutions that
    # differ by 0.03 % (0.33837 / 0.33846): g(p) depends on the path at that level.
    assert r.phi_result == pytest.approx(TABLE_7_6[10.0][2], rel=0.04)
    from solver.homotopy.patient_gait import gait_at

    g10 = gait_at(ocp, rad(10, 10), preop=preop).nominal
    assert r.phi_result == pytest.approx(g10.objective, rel=1e-3)
    assert r.phi_preop == pytest.approx(preop.objective) and r.phi_nominal < r.phi_result < r.phi_preop
    assert r.verdict == "recommended" and r.margin == pytest.approx(r.phi_preop - r.phi_result)
    s = r.summary()
    assert s["lower_level_solves"] <= 23, s["lower_level_solves"]
    assert s["homotopy_solves"] == 4
    assert all(e["status"] == "success" for e in s["evaluations"])
    assert all(OMEGA.contains(rad(*e["p_deg"]), 1e-9) for e in s["evaluations"])
    assert r.result.checks["all_passed"], r.result.checks
    assert s["jump_near_answer"] == ""  # a smooth φ at the corner


def _evaluation(p: list[float], value: float, status: str = "success") -> dict:
    return {"index": 1, "start": 0, "p": p, "value": value, "objective": value, "status": status, "reason": "",
            "route": "warm", "homotopy_solves": 0, "iterations": 5, "wall_s": 0.1, "gradient": None}


def test_a_jump_of_phi_beside_the_answer_is_named_and_a_smooth_slope_is_not():
    """As a hyperextension best treatment found (right knee, −3.4635° φ 0.2782 beside −3.4668° φ
    0.3684): two gaits 0.006° apart."""
    from solver.bilevel.jumps import jump_near_answer

    box = Box(rad(-10, 0), rad(5, 0))
    best = rad(-3.4635, 0)
    smooth = [_evaluation(list(rad(-3.4635 + d, 0)), 0.2782 + 0.0015 * d) for d in (-0.2, 0.1, 0.25)]
    far = [_evaluation(list(rad(-4.0, 0)), 0.3152), _evaluation(list(rad(-3.47, 0)), 9.0, status="failed")]
    assert jump_near_answer(smooth + far, best, 0.2782, box, str) == ""
    # a steep but smooth φ (0.1 to 0.5 across the range) changes by 8 % of φ over 2 % of it: no jump
    steep = [_evaluation(list(rad(-10 + 15 * x, 0)), 0.1 + 0.4 * x) for x in (0.0, 0.02, 0.5, 1.0)]
    assert jump_near_answer(steep, rad(-10, 0), 0.1, box, str) == ""
    words = jump_near_answer([*smooth, _evaluation(list(rad(-3.4668, 0)), 0.3684)], best, 0.2782, box,
                             lambda p: f"{math.degrees(p[0]):.4f}°")
    assert "jumps from 0.2782 at the answer to 0.3684 at -3.4668°" in words and "more than one gait" in words


@pytest.mark.slow
def test_worst_case_by_another_assessment(ocp, preop, thesis_worst):
    """Mean stance knee flexion (crouch) is worst where the knees may bend most: p at the top."""
    from solver.bilevel.worst_case import analyse

    box = Box(rad(4, 4), rad(6, 6))
    r = analyse(ocp, box, "worst_case", P_NOM, assessment="mean_stance_knee_flexion", preop=preop, starts=2)
    assert r.status == "success", r.reason
    assert r.p_result_deg == pytest.approx([6.0, 6.0], abs=0.05)
    assert r.summary()["starts_agree"] is True and len(r.search.starts) == 2
    crouch = assessment_for(ocp.model, "mean_stance_knee_flexion")
    assert crouch.value(thesis_worst.nominal) < r.phi_result < crouch.value(preop)


@pytest.mark.slow
def test_best_treatment_is_full_correction(ocp, preop):
    from solver.bilevel.worst_case import analyse

    r = analyse(ocp, OMEGA, "best_treatment", preop=preop)
    assert r.status == "success", r.reason
    assert r.p_result_deg == pytest.approx([0.0, 0.0], abs=0.05)
    assert r.phi_result == pytest.approx(TABLE_7_6[0.0][2], rel=0.045)


@pytest.mark.slow
def test_sweep_like_figure_7_13(ocp, preop, thesis_worst):
    from solver.bilevel.worst_case import gait_sweep

    res = gait_sweep(ocp, OMEGA, 3, P_NOM, preop=preop)
    assert res.status == "success", res.reason
    vals = {tuple(round(math.degrees(v)) for v in q["p"]): q["value"] for q in res.points}
    assert len(vals) == 9
    # Largest at the upper corner, smallest at p = 0, and it agrees with BOBYQA's worst case.
    assert max(vals, key=vals.get) == (10, 10) and min(vals, key=vals.get) == (0, 0)
    assert vals[(10, 10)] == pytest.approx(thesis_worst.phi_result, rel=1e-3)


def test_the_starts_join_picks_the_best_that_succeeded_and_agrees_only_when_all_did():
    """One join for a search's starts and a fanned-out job's parts (training.join_starts)."""
    assert join_starts([0.34, 0.3400001, 0.34], [True, True, True], maximise=True) == (1, True)
    assert join_starts([0.30, 0.34], [True, True], maximise=False) == (0, False)
    # A failed start neither wins nor lets the others agree; with none succeeded, the best of all.
    assert join_starts([0.30, 0.99], [True, False], maximise=True) == (0, False)
    assert join_starts([0.30, 0.99], [False, False], maximise=True) == (1, False)
    with pytest.raises(ValueError, match="^starts: "):
        join_starts([], [], maximise=True)
