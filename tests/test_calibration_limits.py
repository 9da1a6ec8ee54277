"""When a calibration is a poor fit (solver/calibration/misfit.py): each limit on its own, in words."""

from __future__ import annotations

from solver.calibration.misfit import poor_fit_because

GOOD_STEPS = {"left": {"measured_s": 0.50, "model_s": 0.52}, "right": {"measured_s": 0.48, "model_s": 0.47}}


def test_a_good_fit_names_nothing():
    assert poor_fit_because({"knee_left": 4.9, "hip_left": 2.0}, {"knee_left": 9.9}, GOOD_STEPS) == []


def test_a_missed_peak_is_poor_though_its_rms_is_not():
    """A swing peak 13.3° off over a tenth of the cycle: 4.7° RMS, under the RMS limit."""
    assert poor_fit_because({"knee_left": 4.71}, {"knee_left": 13.3}, GOOD_STEPS) == [
        "knee left 13.3° at the largest difference (limit 10°)"]


def test_a_cadence_off_by_more_than_a_tenth_is_poor():
    steps = {"left": {"measured_s": 0.54, "model_s": 0.49}, "right": {"measured_s": None, "model_s": 0.40}}
    assert poor_fit_because({"knee_left": 2.0}, {"knee_left": 4.0}, steps) == []  # 9 %
    steps["left"]["model_s"] = 0.48
    assert poor_fit_because({"knee_left": 2.0}, {"knee_left": 4.0}, steps) == [
        "left step time 0.48 s against 0.54 s measured (11 %, limit 10 %)"]


def test_an_rms_above_5_degrees_is_poor():
    assert poor_fit_because({"knee_right": 16.4}, {"knee_right": 30.0}, GOOD_STEPS) == [
        "knee right 16.4° RMS (limit 5°)", "knee right 30.0° at the largest difference (limit 10°)"]


def test_a_result_stored_before_the_limits_is_judged_again():
    """A calibration stored when only the RMS counted (4.8° RMS, 13.5° largest difference): poor now."""
    from solver.calibration.misfit import stored_poor_fit_because

    old = {"poor_fit": False, "rms_deg": {"knee_left": 4.8}, "max_difference_deg": {"knee_left": 13.5},
           "step_times": GOOD_STEPS}
    assert stored_poor_fit_because(old) == ["knee left 13.5° at the largest difference (limit 10°)"]
    assert stored_poor_fit_because({**old, "poor_fit_because": []}) == []  # judged by today's limits already
