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
