"""A population of children and adolescents through the whole analysis; prints one JSON object.

Patients of 15–60 kg and 1.0–1.8 m (segments from body mass and height, Winter 2009 Table 4.1:
``solver/model/anthropometry.py``) with symmetric and asymmetric knee flexion contractures of
0–30° each side. For each: g(p_pre) from the kinematic guess, as the service finds it (from a
reference gait), and by homotopy in θ from the nearest patient solved before it (iterations and
φ of each); a plan correcting the worse knee alone to 5°, a plan correcting both to 5°, and the
worst case of the second over Ω_p = [0°, 10°]² (Training Approach), by the default upper level
and again by BOBYQA, with whether the two agree (p* within 0.5°, φ within 0.1 %: issue 21). A case succeeds when IPOPT
converged and every physical check passed; ``success_rate`` counts the clinical cases (g(p_pre),
the two plans, the worst case) with g(p_pre) as the service finds it (``solve_preop``: by
homotopy from the nearest shipped reference gait, ``reference_gaits.py``); g(p_pre) from the
kinematic guess alone and by homotopy from another patient of the run are counted apart, with
their iterations. ``--seed`` draws other patients (held-out runs), ``--patients`` how many.
One topology: nothing is compiled after the first patient (``compiled_s``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.bilevel.box import Box  # noqa: E402
from solver.bilevel.worst_case import analyse  # noqa: E402
from solver.homotopy.between_patients import from_patient, nearest_patient  # noqa: E402
from solver.homotopy.patient_gait import gait_at, solve_preop  # noqa: E402
from solver.homotopy.reference_gaits import age_for  # noqa: E402
from solver.model.anthropometry import exam_for, patient_from_exam  # noqa: E402
from solver.model.exam import Exam  # noqa: E402
from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.ocp.solution import GaitSolution  # noqa: E402

FIXED = [  # (kg, m, left°, right°): the corners of the range first
    (15.0, 1.00, 0.0, 30.0), (60.0, 1.80, 30.0, 0.0), (26.0, 1.25, 20.0, 5.0), (40.0, 1.50, 25.0, 10.0),
    (20.0, 1.10, 10.0, 10.0), (50.0, 1.60, 30.0, 30.0),
]


def patients(n: int, seed: int) -> list[Exam]:
    rng = np.random.default_rng(seed)
    rows = list(FIXED) if seed == 0 else []
    while len(rows) < n:
        mass = float(rng.uniform(15, 60))
        # height roughly follows mass in growing children (BMI 14–22), clipped to the range
        height = float(np.clip(math.sqrt(mass / rng.uniform(14, 22)), 1.0, 1.8))
        left, right = (float(v) for v in rng.choice(np.arange(0, 31, 5), 2))
        rows.append((round(mass, 1), round(height, 2), left, right))
    return [exam_for(m, h, (lft, rgt), age_years=age_for(h),
                     name=f"{m:g}kg-{h:g}m-{lft:g}-{rgt:g}")
            for m, h, lft, rgt in rows[:n]]


def passed(sol: GaitSolution | None) -> bool:
    return bool(sol is not None and sol.success and sol.checks.get("all_passed"))


def case(name: str, kind: str, sol: GaitSolution | None, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"patient": name, "case": kind, "success": passed(sol)}
    if sol is not None:
        out.update(status=sol.status, reason=sol.reason[:200], objective=round(sol.objective, 4),
                   iterations=sol.iterations, wall_s=round(sol.wall_s, 2),
                   min_foot_height_mm=round(1000 * sol.checks.get("min_foot_height_m", math.nan), 3))
    out.update(extra or {})
    print(json.dumps(out), file=sys.stderr, flush=True)
    return out


def run_patient(exam: Exam, solved: list[GaitSolution]) -> tuple[list[dict[str, Any]], GaitSolution | None]:
    model = patient_from_exam(exam)
    t = time.perf_counter()
    ocp = GaitOCP(model)
    build_s = time.perf_counter() - t
    rows = []
    cold = ocp.solve_from_guess(ocp.model.p())
    rows.append(case(exam.name, "preop (kinematic guess)", cold, {"build_s": round(build_s, 2)}))
    pre = solve_preop(ocp)
    rows.append(case(exam.name, "preop (the service's start)", pre,
                     {"start": pre.start, "objective_difference": round(pre.objective - cold.objective, 4)}))
    near = nearest_patient(ocp, solved)
    if near is not None:
        other = from_patient(ocp, near)
        rows.append(case(exam.name, "preop (homotopy from the nearest patient)", other,
                         {"objective_difference": round(other.objective - pre.objective, 4)}))
    if not passed(pre):
        return rows, None
    c = exam.knee_flexion_contracture_deg
    worse = 0 if c.left >= c.right else 1
    one = list(pre.p)
    one[worse] = min(one[worse], math.radians(5.0))
    for label, p in ((f"plan: {'left' if worse == 0 else 'right'} knee to 5°", tuple(one)),
                     ("plan: both knees to 5°", (math.radians(5.0), math.radians(5.0)))):
        pred = gait_at(ocp, p, preop=pre)
        folds = pred.homotopy.folds if pred.homotopy else 0
        rows.append(case(exam.name, label, pred.nominal, {"homotopy_folds": folds, "reason": pred.reason[:200]}))
    both = (math.radians(5.0), math.radians(5.0))
    box = Box((0.0, 0.0), (math.radians(10.0),) * 2)
    res = analyse(ocp, box, "worst_case", both, preop=pre)
    ref = analyse(ocp, box, "worst_case", both, preop=pre, method="bobyqa")
    rows.append(case(exam.name, "worst case of both knees to 5° on [0°, 10°]²", res.result,
                     {"p_worst_deg": res.p_result_deg, "verdict": res.verdict,
                      "method": res.search.method if res.search else None,
                      "lower_level_solves": res.search.lower_level_solves if res.search else None,
                      "analysis_wall_s": round(res.wall_s, 1),
                      "bobyqa": {"p_worst_deg": ref.p_result_deg, "phi_worst": ref.phi_result,
                                 "lower_level_solves": ref.search.lower_level_solves if ref.search else None,
                                 "analysis_wall_s": round(ref.wall_s, 1)},
                      "methods_agree": agree(res.p_result_deg, res.phi_result, ref.p_result_deg, ref.phi_result)}))
    return rows, pre


def agree(p: list[float] | None, phi: float, p_ref: list[float] | None, phi_ref: float) -> bool:
    """Issue 21's agreement: the same p* within 0.5° and φ within 0.1 %."""
    return bool(p is not None and p_ref is not None and max(abs(a - b) for a, b in zip(p, p_ref, strict=True)) <= 0.5
                and abs(phi - phi_ref) <= 1e-3 * abs(phi_ref))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--patients", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    solved: list[GaitSolution] = []
    for exam in patients(args.patients, args.seed):
        r, pre = run_patient(exam, solved)
        rows += r
        if pre is not None:
            solved.append(pre)
    homotopy = [r for r in rows if "nearest" in r["case"]]
    clinical = [r for r in rows if "nearest" not in r["case"] and "kinematic" not in r["case"]]
    service = [r for r in rows if "service" in r["case"]]
    ok = sum(r["success"] for r in clinical)
    cold = {r["patient"]: r for r in rows if "kinematic" in r["case"]}
    worst = [r for r in rows if "bobyqa" in r]
    print(json.dumps({
        "seed": args.seed, "patients": args.patients, "cases": rows, "succeeded": ok, "total": len(clinical),
        "success_rate": round(ok / len(clinical), 3),
        "patient_homotopy_succeeded": sum(r["success"] for r in homotopy), "patient_homotopy_tried": len(homotopy),
        "iterations_kinematic_guess": sum(cold[r["patient"]].get("iterations", 0) for r in homotopy),
        "iterations_patient_homotopy": sum(r.get("iterations", 0) for r in homotopy),
        "preop_kinematic_guess_succeeded": sum(r["success"] for r in rows if "kinematic" in r["case"]),
        "preop_from_a_reference_gait": sum("reference gait" in str(r.get("start", "")) for r in service),
        "iterations_preop_kinematic_guess": sum(r.get("iterations", 0) for r in cold.values()),
        "iterations_preop_service": sum(r.get("iterations", 0) for r in service),
        "worst_case_methods_agree": sum(bool(r.get("methods_agree")) for r in worst),
        "worst_cases_compared": len(worst),
        "lower_level_solves_default": sum(r.get("lower_level_solves") or 0 for r in worst),
        "lower_level_solves_bobyqa": sum(r["bobyqa"]["lower_level_solves"] or 0 for r in worst),
        "worst_case_s_default": round(sum(r.get("analysis_wall_s") or 0 for r in worst), 1),
        "worst_case_s_bobyqa": round(sum(r["bobyqa"]["analysis_wall_s"] or 0 for r in worst), 1),
        "wall_s": round(time.perf_counter() - t0, 1),
    }))


if __name__ == "__main__":
    main()
