import json
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = str(Path(__file__).parent.parent / "examples" / "crouch_patient.json")


def run(*args):
    return subprocess.run([sys.executable, "-m", "solver.cli", *args], capture_output=True, text=True, timeout=1200)


def test_bad_p_is_rejected_naming_the_field():
    r = run("solve", EXAMPLE, "--p-deg", "130,5", "--json")
    assert r.returncode != 0
    assert "knee_left_lower" in r.stderr + r.stdout


def test_bad_patient_file_names_the_field(tmp_path):
    d = json.loads(Path(EXAMPLE).read_text())
    d["segments"]["thigh_right"]["mass_kg"] = -2
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(d))
    r = run("solve", str(f), "--json")
    assert r.returncode != 0
    assert "thigh_right.mass_kg" in r.stderr


def test_unparseable_degrees():
    r = run("predict", EXAMPLE, "--nominal-deg", "five,5")
    assert r.returncode == 2
    assert "--nominal-deg" in r.stderr


@pytest.mark.slow
def test_predict_json():
    r = run("predict", EXAMPLE, "--nominal-deg", "5,5", "--steps", "4", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for k in ("status", "objective", "T1", "T2", "iterations", "wall_s"):
        assert k in out
    assert out["status"] == "success"
    assert len(out["homotopy"]["steps"]) == 4
    assert abs(out["objective"] - 0.2681) / 0.2681 < 0.04


@pytest.mark.slow
def test_solve_json():
    r = run("solve", EXAMPLE, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["status"] == "success" and out["p_deg"] == [20.0, 20.0]
    assert abs(out["objective"] - 0.5314) / 0.5314 < 0.04


def test_rocket_car_json():
    r = run("rocket-car", "--lower", "2.7", "--upper", "3.3", "--approach", "classical", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["feasible"] is True and abs(out["T"] - out["T_closed_form"]) < 0.02 and out["p_worst"] == 3.3
    r = run("rocket-car", "--lower", "0", "--upper", "9", "--approach", "classical", "--json")
    out = json.loads(r.stdout)
    assert r.returncode == 0 and out["feasible"] is False and out["T"] is None
    r = run("rocket-car", "--lower", "5", "--upper", "1", "--json")
    assert r.returncode == 2 and "lower" in r.stderr


def test_gaitplan_entry_point_has_service_and_solver_commands():
    r = subprocess.run([sys.executable, "-m", "service.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "worst-case" in r.stdout and "serve" in r.stdout
    r = subprocess.run([sys.executable, "-m", "service.cli", "serve", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "--data-dir" in r.stdout


def test_create_key_prints_only_the_key(tmp_path):
    r = subprocess.run([sys.executable, "-m", "service.cli", "create-key", "clinic-x", "--data-dir", str(tmp_path)],
                       capture_output=True, text=True, env={**__import__("os").environ, "DATABASE_URL": ""})
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("\n") == 1 and r.stdout.startswith("gp_")


def test_switched_walker_json():
    r = run("switched-walker", "--gamma-acc", "2.6e-3", "--compare", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("t_f", "switches", "mode_sequence", "max_fractional_alpha", "max_fractional_theta",
                "homotopy_iterations", "wall_s"):
        assert key in out
    assert out["homotopy_iterations"] == 2 and out["mode_sequence"] == [1, 2, 1, 2] and out["switches"] == 3
    assert [i["intervals"] for i in out["iterations"]][0] == 20
    assert out["fixed_order"]["status"] == "success" and out["fixed_order"]["steps"] == 4


@pytest.mark.parametrize(("args", "field"), [(["--indicators", "involved"], "indicators"),
                                             (["--rho", "1.5"], "rho"), (["--gamma0", "0"], "gamma0"),
                                             (["--steps", "0"], "steps")])
def test_switched_walker_bad_input(args, field):
    r = run("switched-walker", *args)
    assert r.returncode == 2
    assert field in r.stderr


@pytest.mark.parametrize(("args", "words"), [
    (("solve", EXAMPLE, "--parameters", "knee_left_tau_max", "--p-deg", "50"), "--p-deg: knee_left_tau_max"),
    (("worst-case", EXAMPLE, "--parameters", "ankle_left_lower", "--nominal", "5", "--box", "0:10"), "choose from"),
    # a calibration's parameter (the stride length) is no intervention's, as in the service
    (("worst-case", EXAMPLE, "--parameters", "x_end", "--nominal", "0.9", "--box", "0.8:1"),
     "--parameters: a parameter that cannot be chosen here: 'x_end'"),
    (("worst-case", EXAMPLE, "--parameters", "knee_left_tau_max", "--nominal", "5000", "--box", "1:10"),
     "--nominal: p.knee_left_tau_max: must be between 1 and 1000"),
    (("worst-case", EXAMPLE, "--nominal-deg", "5,5"), "--box: required"),
    (("worst-case", EXAMPLE, "--nominal", "5,5", "--nominal-deg", "5,5", "--box-deg", "0:10,0:10"), "not both"),
    (("sweep", EXAMPLE, "--parameters", "thigh_left_mass", "--box", "9:x"), "--box[0]: expected LO:HI"),
    (("worst-case", EXAMPLE, "--nominal-deg", "5,5", "--box-deg", "0:10,0:10", "--rel-tol", "nan"),
     "--rel-tol: must be a number between 0 and 1"),
    (("best-treatment", EXAMPLE, "--box-deg", "0:10,0:10", "--rel-tol", "-1"), "--rel-tol: must be a number"),
    # a negative value after its option is the option's value, as with '=': here it is checked
    (("worst-case", EXAMPLE, "--nominal-deg", "-1,5", "--box-deg", "-180:-2,0:10"),
     "--box-deg.knee_left_lower: -180° is outside"),
])
def test_bad_intervention_flags_exit_2_naming_the_flag(args, words):
    r = run(*args, "--json")
    assert r.returncode == 2, r.stderr
    assert words in r.stderr, r.stderr


def test_negative_values_after_their_option_are_values():
    from solver.cli import attach_negative_values

    assert attach_negative_values(["best-treatment", "f.json", "--box-deg", "-20:10", "--nominal-deg", "-5,-5",
                                   "--json"]) == ["best-treatment", "f.json", "--box-deg=-20:10",
                                                  "--nominal-deg=-5,-5", "--json"]
    kept = ["solve", "f.json", "--p-deg=-5,5", "-h"]
    assert attach_negative_values(kept) == kept


def test_the_text_output_names_each_starts_caveat():
    """A start whose gradients were doubted, or that stopped at its limit of evaluations, gets a
    line in the text output (before, only the JSON said so)."""
    from solver.cli_analyses import _start_notes

    out = {"parameters": ["knee_right_lower"], "starts": [
        {"start_deg": [-5.0], "method": "gradient", "method_note": "φ(g(p)) is not smooth there",
         "nlopt_result": "CONVERGENCE"},
        {"start_deg": [-3.0], "method": "bobyqa", "method_note": "", "nlopt_result": "xtol reached"},
        {"start_deg": [-6.0], "method": "gradient, then bobyqa", "method_note": "",
         "nlopt_result": "maximum evaluations reached"}]}
    lines = _start_notes(out)
    assert len(lines) == 2
    assert lines[0].startswith("  start 1 (") and lines[0].endswith(
        "gradient: φ(g(p)) is not smooth there; the gradient's answer was kept, and --method auto or bobyqa would "
        "search on")
    assert lines[1].startswith("  start 3 (") and "stopped at its limit of evaluations" in lines[1]


def test_a_derivative_per_compound_unit_puts_the_unit_in_parentheses():
    """'per (s/rad)', not '/s/rad', which reads as per second per radian."""
    from solver.cli_analyses import _per

    assert _per("knee_left_damping") == "(s/rad)" and _per("knee_left_c_lower") == "(1/rad)"
    assert _per("knee_left_lower") == "°" and _per("knee_left_tau_max") == "N·m"
