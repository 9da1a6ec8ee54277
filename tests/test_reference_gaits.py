"""The shipped reference gaits: current with the NLP, covering the clinic's range, and the start
of a new child's pre-operative solve (solver/homotopy/reference_gaits.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.homotopy import reference_gaits as ref
from solver.homotopy.between_patients import REFERENCE_START, theta_distance
from solver.homotopy.patient_gait import solve_preop
from solver.model.anthropometry import exam_for, patient_from_exam
from solver.ocp.gait_ocp import GaitOCP
from solver.problems.gait7 import thesis_patient


def test_the_shipped_gaits_are_the_grids_solutions_of_todays_nlp() -> None:
    """One converged, physically checked gait per reference child, at that child's own θ and
    p_pre, of the default transcription's topology: after a change of the NLP this fails until
    ``python -m solver.homotopy.reference_gaits`` has been run."""
    gaits, exams = ref.load(), ref.reference_exams()
    assert len(gaits) == len(exams) == len(ref.SIZES)
    ocp = GaitOCP(patient_from_exam(exams[0]))
    for gait, exam in zip(gaits, exams, strict=True):
        model = patient_from_exam(exam)
        assert gait.start == exam.name
        assert gait.success and ocp.physical_checks(gait)["all_passed"], (exam.name, gait.reason)
        assert gait.topology == ocp.topology_family and len(gait.w) == ocp.layout.size
        np.testing.assert_allclose(gait.theta, model.theta(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(gait.p, model.p(), rtol=0, atol=1e-12)
        assert math.isfinite(gait.objective) and len(gait.lam_g) > 0 and len(gait.lam_x) == len(gait.w)


def test_every_child_of_the_clinics_range_is_near_a_reference_and_the_thesis_adult_is_not() -> None:
    """Children of 15–60 kg, 1.0–1.8 m (BMI 14–22) with knee contractures 0–30° each side lie
    within ``RADIUS`` of a reference; the thesis's adult does not (Table 7.6)."""
    thetas = [g.theta for g in ref.load()]
    rng = np.random.default_rng(7)
    for _ in range(60):
        mass = float(rng.uniform(15, 60))
        height = float(np.clip(math.sqrt(mass / rng.uniform(14, 22)), 1.0, 1.8))
        knees = (float(rng.uniform(0, 30)), float(rng.uniform(0, 30)))
        theta = patient_from_exam(exam_for(mass, height, knees, age_years=ref.age_for(height))).theta()
        assert min(theta_distance(t, theta) for t in thetas) <= ref.RADIUS, (mass, height, knees)
    assert ref.nearest_reference(GaitOCP(thesis_patient())) is None


@pytest.mark.slow
def test_a_new_unilateral_child_starts_from_the_nearest_reference() -> None:
    """A child on no grid point (33 kg, 1.36 m, knees 25°/5°): g(p_pre) by homotopy in θ from a
    reference, named in ``start``; the last solve is the child's own NLP at its own θ, and the
    gait passes every physical check."""
    exam = exam_for(33.0, 1.36, (25.0, 5.0), age_years=ref.age_for(1.36))
    ocp = GaitOCP(patient_from_exam(exam))
    source = ref.nearest_reference(ocp)
    assert source is not None and source.start.startswith(REFERENCE_START)
    sol = solve_preop(ocp)
    assert sol.success and sol.checks["all_passed"], sol.reason
    assert sol.start.startswith("patient homotopy") and sol.start.endswith(f"from {source.start}"), sol.start
    np.testing.assert_allclose(sol.theta, ocp.model.theta(), rtol=0, atol=1e-12)
    assert sol.p_deg == pytest.approx([25.0, 5.0])
    # A KKT point of the child's own NLP: a warm start from it stays there.
    again = ocp.solve(ocp.model.p(), sol)
    assert again.success and again.iterations <= 5
    assert again.objective == pytest.approx(sol.objective, rel=1e-6)


@pytest.mark.slow
def test_the_thesis_adult_starts_from_the_nearest_reference_in_one_solve(ocp, preop) -> None:
    """The adult lies beyond ``RADIUS``: g(p_pre) is one solve of its own NLP from the nearest
    reference, in a fraction of the kinematic guess's iterations, to a gait that passes every
    check and is no worse by φ (7.31) than the one the kinematic guess reaches."""
    source = ref.nearest_reference(ocp, radius=math.inf)
    assert source is not None and ref.nearest_reference(ocp) is None
    assert preop.success and preop.checks["all_passed"], preop.reason
    assert preop.start == f"patient homotopy in one solve from {source.start}", preop.start
    np.testing.assert_allclose(preop.theta, ocp.model.theta(), rtol=0, atol=1e-12)
    cold = ocp.solve_from_guess(ocp.model.p())
    assert cold.success
    assert preop.iterations * 3 <= cold.iterations, (preop.iterations, cold.iterations)
    assert preop.objective <= cold.objective * (1 + 1e-6), (preop.objective, cold.objective)
    again = ocp.solve(ocp.model.p(), preop)
    assert again.success and again.iterations <= 5
    assert again.objective == pytest.approx(preop.objective, rel=1e-5)


@pytest.mark.slow
def test_where_the_one_solve_from_afar_fails_the_steps_then_the_kinematic_guess_take_over() -> None:
    """Beyond ``RADIUS`` the nearest reference's knee angles can lie outside the patient's bounds:
    the one solve meets no number at once. Within ``STEPS_RADIUS`` (34 kg, knees 5°/40°) the
    homotopy's steps follow; beyond it (100 kg, 2.00 m, 10°/30°) the kinematic guess. Every
    attempt's iterations are counted, and the start says what failed before it."""
    mid = GaitOCP(patient_from_exam(exam_for(34.0, 1.31, (5.0, 40.0), age_years=ref.age_for(1.31))))
    far = GaitOCP(patient_from_exam(exam_for(100.0, 2.0, (10.0, 30.0), age_years=ref.age_for(2.0))))
    for ocp in (mid, far):
        assert ref.nearest_reference(ocp) is None
    assert ref.nearest_reference(mid, radius=ref.STEPS_RADIUS) is not None
    assert ref.nearest_reference(far, radius=ref.STEPS_RADIUS) is None
    events: list[dict] = []
    sol = solve_preop(mid, progress=events.append)
    assert sol.success and sol.checks["all_passed"], sol.reason
    assert sol.start.startswith("patient homotopy (") and sol.start.endswith(")"), sol.start
    assert sol.iterations == mid.ipopt_iterations
    assert [e["message"] for e in events if e.get("fraction") == 0.0] == [
        "from " + ref.nearest_reference(mid, radius=math.inf).start + ": in one solve",
        "from " + ref.nearest_reference(mid, radius=math.inf).start + ": 7 steps"]
    sol = solve_preop(far)
    assert sol.success and sol.checks["all_passed"], sol.reason
    assert sol.start.startswith("kinematic guess"), sol.start
    assert ", after homotopy between patients failed in one solve: " in sol.start, sol.start
    assert sol.iterations == far.ipopt_iterations
