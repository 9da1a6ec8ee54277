"""``gaitplan patient --exam``, ``gaitplan solve --mot`` and ``gaitplan calibrate`` as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from solver.measured.read import read_gait
from solver.model.patient import PatientModel

from .gait_files import noisy, synthetic, write_csv, write_mot

EXAM = {"age_years": 9, "sex": "female", "body_mass_kg": 28.5, "height_m": 1.32,
        "knee_flexion_contracture_deg": {"left": 15, "right": 5}, "gmfcs": "II", "topography": "unilateral_left"}


def gaitplan(*args: str, timeout: float = 1200) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "service.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_a_patient_from_an_exam_file(tmp_path):
    exam = tmp_path / "exam.json"
    exam.write_text(json.dumps(EXAM))
    r = gaitplan("patient", "--exam", str(exam))
    assert r.returncode == 0, r.stderr
    model = PatientModel.from_dict(json.loads(r.stdout))
    assert sum(s.mass for s in model.segments().values()) == pytest.approx(28.5)
    out = tmp_path / "patient.json"
    assert gaitplan("patient", "--exam", str(exam), "--out", str(out)).returncode == 0
    assert PatientModel.load(out) == model


@pytest.mark.parametrize("exam, words", [
    ({**EXAM, "height_m": 3.0}, "height_m: "), ({**EXAM, "knee_flexion_contracture_deg": 10}, "knee_flexion"),
    (None, "no such file"), ("{", "not JSON"),
])
def test_a_bad_exam_exits_2_naming_the_field(tmp_path, exam, words):
    path = tmp_path / "exam.json"
    if exam is not None:
        path.write_text(exam if isinstance(exam, str) else json.dumps(exam))
    r = gaitplan("patient", "--exam", str(path))
    assert r.returncode == 2 and words in r.stderr, r.stderr


def test_the_solver_commands_take_an_exam_where_they_take_a_patient(tmp_path):
    """PATIENT.json may be the physical exam itself: the same model as ``patient --exam`` builds;
    a bad exam exits 2 naming its field before anything is solved."""
    from solver.cli_common import load_patient
    from solver.model.anthropometry import patient_from_exam
    from solver.model.exam import Exam

    exam = tmp_path / "exam.json"
    exam.write_text(json.dumps(EXAM))
    assert load_patient(str(exam)) == patient_from_exam(Exam.parse(EXAM))
    r = gaitplan("worst-case", str(exam), "--nominal-deg", "5,5", timeout=120)
    assert r.returncode == 2 and "--box: required" in r.stderr, r.stderr
    for bad, field in (({**EXAM, "height_m": 3.0}, "height_m: "),
                       ({k: v for k, v in EXAM.items() if k != "knee_flexion_contracture_deg"},
                        "knee_flexion_contracture_deg: ")):
        exam.write_text(json.dumps(bad))
        r = gaitplan("worst-case", str(exam), "--nominal-deg", "5,5", "--box-deg", "0:10,0:10", timeout=120)
        assert r.returncode == 2 and field in r.stderr, r.stderr


def test_calibrate_refuses_bad_input_before_solving(tmp_path):
    exam = tmp_path / "exam.json"
    exam.write_text(json.dumps(EXAM))
    patient = tmp_path / "p.json"
    gaitplan("patient", "--exam", str(exam), "--out", str(patient))
    bad_gait = write_csv(synthetic(), tmp_path / "walk.csv", events=False)
    for args, words in ((["--gait", str(bad_gait)], "no events"),
                        (["--gait", str(tmp_path / "none.c3d")], "--gait: no such file"),
                        (["--gait", str(bad_gait), "--fit", "knee_left_tau_max"],
                         "--fit: a parameter that cannot be chosen here"),
                        (["--gait", str(bad_gait), "--fit", "hip_left_lower"], "--fit: "),
                        (["--gait", str(bad_gait), "--max-evaluations", "1"],
                         "--max-evaluations: must be between 5 and 200, got 1"),):
        r = gaitplan("calibrate", str(patient), *args, timeout=120)
        assert r.returncode == 2 and words in r.stderr, (args, r.stderr)


@pytest.mark.slow
def test_a_solved_gait_written_as_mot_calibrates_back_to_its_bounds(tmp_path):
    """solve --mot at 25°/8° (the thesis patient, whose pre-operative gait solves fastest); with
    1° Gaussian noise on every angle, calibrate from its 20°/20° finds them within 0.5° and an
    RMS near the noise (an exam-built child: tests/test_service_worker.py)."""
    patient = Path(__file__).parent.parent / "examples" / "crouch_patient.json"
    mot = tmp_path / "truth.mot"
    r = gaitplan("solve", str(patient), "--p-deg", "25,8", "--mot", str(mot), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["mot"] == str(mot) and "right_foot_strike=0," in mot.read_text()
    noisy_mot = write_mot(noisy(read_gait(mot.read_bytes(), mot.name), 1.0, seed=5), tmp_path / "noisy.mot")
    out = tmp_path / "calibrated.json"
    r = gaitplan("calibrate", str(patient), "--gait", str(noisy_mot), "--json", "--out", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["status"] == "success" and not res["poor_fit"]
    assert res["fitted"]["knee_left_lower"] == pytest.approx(25.0, abs=0.5)
    assert res["fitted"]["knee_right_lower"] == pytest.approx(8.0, abs=0.5)
    assert set(res["rms_deg"]) == {"hip_left", "knee_left", "hip_right", "knee_right"}
    assert all(0.5 < v < 1.3 for v in res["rms_deg"].values()), res["rms_deg"]
    assert res["lower_level_solves"] > 1 and res["wall_s"] > 0
    calibrated = PatientModel.load(out)
    assert PatientModel.from_dict(res["calibrated_patient"]) == calibrated
    assert calibrated.parameters == ("knee_left_lower", "knee_right_lower")
    assert res["message"].startswith("good fit") and res["start"] == {"knee_left_lower": 20.0, "knee_right_lower": 20.0}
