"""Calibration of two knee bounds to a measured gait (issue: ≤ 60 s on this machine); one JSON object.

Each case is a synthetic truth — a gait the project predicts at known bounds (homotopy from the
patient's pre-operative gait), with 1° Gaussian noise on every angle, written as a file (.mot
or C3D, the tests' writer) and read back — and its calibration from the patient's own values.
``calibration_s`` is the fit alone (BOBYQA, the lower-level solves and the branch checks, the
pre-operative gait given, as a calibrate job has it); ``preop_s`` the pre-operative solve from
the kinematic guess; compiled solvers already on disk.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.calibration.fit import calibrate  # noqa: E402
from solver.export.opensim_mot import to_mot  # noqa: E402
from solver.homotopy.patient_gait import gait_at, solve_preop  # noqa: E402
from solver.measured.gait import solution_as_measured  # noqa: E402
from solver.measured.read import read_gait  # noqa: E402
from solver.model.anthropometry import patient_from_exam  # noqa: E402
from solver.model.exam import Exam  # noqa: E402
from solver.model.patient import PatientModel  # noqa: E402
from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.problems.gait7 import thesis_patient  # noqa: E402
from tests.gait_files import noisy, write_c3d, write_mot  # noqa: E402

CHILD = Exam.parse({"age_years": 9, "body_mass_kg": 28.5, "height_m": 1.32,
                    "knee_flexion_contracture_deg": {"left": 15, "right": 5}})
CASES = [  # (label, patient, truth in degrees, file format, noise seed)
    ("thesis patient, truth 12°/6°, .mot", "thesis", (12.0, 6.0), "mot", 1),
    ("thesis patient, truth 12°/6°, C3D", "thesis", (12.0, 6.0), "c3d", 2),
    ("thesis patient, truth 8°/14°, C3D", "thesis", (8.0, 14.0), "c3d", 3),
    ("child 9 y 28.5 kg 1.32 m, exam 15°/5°, truth 25°/8°, .mot", "child", (25.0, 8.0), "mot", 4),
]


def main() -> None:
    out: dict[str, object] = {"cpu_count": os.cpu_count(), "noise_deg": 1.0, "cases": []}
    patients: dict[str, PatientModel] = {"thesis": thesis_patient(), "child": patient_from_exam(CHILD)}
    solved: dict[str, tuple[GaitOCP, object, float]] = {}
    with tempfile.TemporaryDirectory() as d:
        for label, who, truth_deg, fmt, seed in CASES:
            if who not in solved:
                ocp = GaitOCP(patients[who])
                t = time.perf_counter()
                pre = solve_preop(ocp)
                solved[who] = (ocp, pre, time.perf_counter() - t)
            ocp, pre, preop_s = solved[who]
            truth = gait_at(ocp, tuple(math.radians(v) for v in truth_deg), preop=pre).nominal
            measured = (read_gait(to_mot(truth).encode(), "truth.mot") if fmt == "mot"
                        else solution_as_measured(truth, cycles=2))
            path = Path(d) / f"case.{fmt}"
            (write_mot if fmt == "mot" else write_c3d)(noisy(measured, 1.0, seed), path)
            gait = read_gait(path.read_bytes(), path.name)
            t = time.perf_counter()
            res = calibrate(ocp, gait, preop=pre)
            wall = time.perf_counter() - t
            r = res.result
            errors = [abs(r["fitted"][n] - v) for n, v in zip(r["fit"], truth_deg, strict=True)]
            case = {"case": label, "status": res.status, "truth_deg": list(truth_deg),
                    "fitted_deg": [round(r["fitted"][n], 3) for n in r["fit"]], "max_error_deg": round(max(errors), 3),
                    "rms_deg": {k: round(v, 3) for k, v in r["rms_deg"].items()}, "poor_fit": r["poor_fit"],
                    "lower_level_solves": r["lower_level_solves"], "upper_level_evaluations": len(res.evaluations),
                    "calibration_s": round(wall, 2), "preop_s": round(preop_s, 2)}
            print(json.dumps(case), file=sys.stderr, flush=True)
            out["cases"].append(case)  # type: ignore[union-attr]
    cases = out["cases"]
    assert isinstance(cases, list)
    out |= {"max_calibration_s": max(c["calibration_s"] for c in cases),
            "median_calibration_s": sorted(c["calibration_s"] for c in cases)[len(cases) // 2],
            "max_error_deg": max(c["max_error_deg"] for c in cases),
            "all_within_1deg": all(c["max_error_deg"] < 1.0 and c["status"] == "success" for c in cases),
            "max_lower_level_solves": max(c["lower_level_solves"] for c in cases)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
