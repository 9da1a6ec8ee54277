"""Calibration against synthetic truths: a gait the project predicts at known parameters, with
1° Gaussian noise on every angle, written as C3D and as .mot; the fit must recover the
parameters within 1° and leave an RMS near the noise. Real IPOPT solves (slow). An exam-built
child is calibrated through the API (tests/test_service_worker.py), a noisy .mot through the CLI
(tests/test_cli_clinic_data.py); benchmarks/calibration.py runs more truths."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from solver.calibration.fit import calibrate
from solver.export.opensim_mot import COLUMNS, to_mot
from solver.homotopy.patient_gait import gait_at
from solver.measured.gait import MeasuredGait, model_cycles, solution_as_measured
from solver.measured.read import read_gait
from solver.model.parameters import to_units
from solver.model.patient import PatientModel
from solver.ocp.gait_ocp import GaitOCP

from .gait_files import noisy, synthetic, write_c3d
from .service_helpers import rad

pytestmark = pytest.mark.slow
NOISE_DEG = 1.0


def _assert_recovered(res, truth: dict[str, float], tol: float = 1.0) -> None:
    assert res.status == "success", res.reason
    for name, value in truth.items():
        assert abs(res.result["fitted"][name] - value) < tol, (name, res.result["fitted"], truth)
    for curve, rms in res.result["rms_deg"].items():
        assert 0.5 * NOISE_DEG < rms < 1.3 * NOISE_DEG, (curve, res.result["rms_deg"])
    assert not res.result["poor_fit"] and "good fit" in res.result["message"]
    assert res.model is not None  # the branch checks solve more than the evaluations:
    solved = sum((e["route"] != "memory") + e["homotopy_solves"] for e in res.evaluations)
    assert res.result["lower_level_solves"] > solved


def _truth(ocp, preop, p_deg):
    pred = gait_at(ocp, rad(*p_deg), preop=preop)
    assert pred.status == "success", pred.reason
    return pred.nominal


@pytest.fixture(scope="module")
def truth(ocp, preop):
    """The thesis patient with knee contractures of 12° (left) and 6° (right)."""
    return _truth(ocp, preop, (12.0, 6.0))


OPENSIM_READ = """
import json, sys
import opensim
opensim.Logger.setLevelString("Off")
t = opensim.TimeSeriesTable(sys.argv[1])
print(json.dumps({"labels": list(t.getColumnLabels()), "time": list(t.getIndependentColumn()),
                  "meta": {k: t.getTableMetaDataAsString(k) for k in t.getTableMetaDataKeys()},
                  "knee_angle_l": list(t.getDependentColumn("knee_angle_l").to_numpy())}))
"""


def test_our_mot_reads_back_as_opensim_and_gaitplan_read_it(truth, tmp_path):
    """OpenSim 4.6's own reader (in a process of its own: its Moco links another CasADi)."""
    text = to_mot(truth)
    path = tmp_path / "truth.mot"
    path.write_text(text)
    r = subprocess.run([sys.executable, "-c", OPENSIM_READ, str(path)], capture_output=True, text=True,
                       timeout=120, check=True)
    table = json.loads(r.stdout.strip().splitlines()[-1])
    assert table["labels"] == list(COLUMNS[1:])
    meta = table["meta"]
    assert meta["inDegrees"] == "yes" and meta["periodic"] == "yes"
    assert [float(v) for v in meta["left_foot_strike"].split(",")] == pytest.approx([truth.T1])
    back = read_gait(text.encode(), "truth.mot")
    assert np.allclose(-np.asarray(table["knee_angle_l"]),
                       np.interp(table["time"], back.t, back.angles["knee_flexion_left"]), atol=1e-6)
    ours, theirs = back.cycles(), model_cycles(truth)
    for k in theirs.curves:
        assert np.max(np.abs(ours.curves[k] - theirs.curves[k])) < 0.3, k  # .mot rows are 1/5 of an interval apart
    assert ours.step_time_s == pytest.approx(theirs.step_time_s, abs=1e-6)


def test_calibration_from_a_noisy_c3d_recovers_the_contractures(ocp, preop, truth, tmp_path):
    path = write_c3d(noisy(solution_as_measured(truth, cycles=2), NOISE_DEG, seed=1), tmp_path / "truth.c3d")
    res = calibrate(ocp, read_gait(path.read_bytes(), path.name), preop=preop)
    _assert_recovered(res, {"knee_left_lower": 12.0, "knee_right_lower": 6.0})
    assert res.result["start"] == {"knee_left_lower": 20.0, "knee_right_lower": 20.0}
    assert res.result["rms_start_deg"]["knee_left"] > 5.0  # the patient before calibration did not fit
    # The job's result and the CLI's --json: strict JSON, whose calibrated patient reads back
    # with the fitted contractures.
    back = json.loads(json.dumps(res.summary(), allow_nan=False))
    fitted = PatientModel.from_dict(back["calibrated_patient"])
    assert set(back["fitted"]) == {"knee_left_lower", "knee_right_lower"}
    for name, value in back["fitted"].items():
        assert to_units((name,), [fitted.value(name)])[0] == pytest.approx(value, abs=1e-9), name


def test_calibration_fits_the_stride_length_too(ocp, preop):
    """Another fit than the default: the left contracture and the stride length (7.26)."""
    two = GaitOCP(ocp.model.with_parameters(("knee_left_lower", "x_end")))
    start = two.solve(two.model.p(), preop)
    assert start.success, start.reason
    truth = gait_at(two, (math.radians(14.0), 0.84), preop=start).nominal
    assert truth.success, truth.reason
    res = calibrate(two, noisy(solution_as_measured(truth, cycles=2), NOISE_DEG, seed=4), preop=start)
    _assert_recovered(res, {"knee_left_lower": 14.0})
    assert abs(res.result["fitted"]["x_end"] - 0.84) < 0.01
    assert res.model.parameters == ("knee_left_lower", "x_end")


def test_a_gait_the_model_cannot_walk_is_called_a_poor_fit(ocp, preop):
    """A made-up recording (knee swinging 10°–60° over a 1.1 s stride): whatever the bounds, the
    model's hips and knees stay far from it, and the result says so."""
    res = calibrate(ocp, synthetic(), preop=preop, max_evals=12)
    assert res.status == "success", res.reason
    assert res.result["poor_fit"] and max(res.result["rms_deg"].values()) > 5.0
    assert "cannot reproduce this child's measured gait" in res.result["message"]


def test_the_measured_gait_and_the_model_compare_on_the_same_cycles(truth):
    """A solution turned into a recording reads as the solution: each side's own cycle."""
    rec: MeasuredGait = solution_as_measured(truth, cycles=3)
    mine, model = rec.cycles(), model_cycles(truth)
    assert mine.cycles == {"left": 2, "right": 3}
    for k in model.curves:  # linear between 100 Hz samples: the velocity jumps at the impacts show
        err = np.abs(mine.curves[k] - model.curves[k])
        assert np.max(err[2:-2]) < 0.2 and np.max(err) < 2.5, k
    assert mine.stance_percent["right"] == pytest.approx(100 * truth.T1 / truth.T2, abs=1e-6)
