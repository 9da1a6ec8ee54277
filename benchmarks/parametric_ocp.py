"""One NLP per topology: per-iteration speed against the transcription before θ, and a new
patient's first solve in a fresh process; prints one JSON object.

Three transcriptions solve the thesis patient in one run (g(p_pre) from the kinematic guess, then
the homotopy 20° → 5° in 4 steps): ``chain`` is the default (the planar chain in θ, the contact
projected at every node), ``chain, finer landing interval`` the same with each phase's last
interval on 8 RK4 substeps (``OCPOptions.landing_substeps``), ``biorbd`` the one before θ (RBDL
with the patient's numbers baked in, one graph per patient). ``iteration_ratio`` = chain's
s/iteration over biorbd's, ``landing_iteration_ratio`` the finer landing's over chain's. Both
depend on the path IPOPT takes (restoration phases and line searches cost more than a plain
iteration, and the transcriptions may reach other local minima), so every transcription also
reports ``evaluation_ms``: IPOPT's Hessian of the Lagrangian, constraint Jacobian and
constraints at one point (the kinematic guess, the same multipliers), the bulk of an iteration,
the transcriptions taking turns; ``evaluation_ratio`` compares chain with biorbd,
``landing_evaluation_ratio`` the finer landing with chain, ``mirror_evaluation_ratio`` chain
(phase 2 through the legs' mirror, solver/dynamics/mirror.py) with ``chain, unmirrored`` (both
phases compiled; evaluated only)."""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from solver.homotopy.continuation import homotopy  # noqa: E402
from solver.model.anthropometry import exam_for, patient_from_exam  # noqa: E402
from solver.model.exam import Exam  # noqa: E402
from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.ocp.options import OCPOptions  # noqa: E402
from solver.problems.gait7 import thesis_patient  # noqa: E402

NEW_PATIENTS = {
    "child 18 kg, 1.08 m, knees 15°/15°": exam_for(18.0, 1.08, (15.0, 15.0), age_years=5.0),
    "child 26 kg, 1.25 m, unilateral 20°/5°": exam_for(26.0, 1.25, (20.0, 5.0), age_years=8.0),
    "adolescent 50 kg, 1.60 m, 25°/10°": exam_for(50.0, 1.60, (25.0, 10.0), age_years=14.0),
}


def transcription(label: str, options: OCPOptions) -> dict[str, object]:
    t = time.perf_counter()
    ocp = GaitOCP(thesis_patient(), options)
    build_s = time.perf_counter() - t
    pre = ocp.solve_from_guess(ocp.model.p())
    h = homotopy(ocp, pre, (math.radians(5.0),) * 2, 4)
    sols = [pre, *h.solutions]
    iters = sum(s.iterations for s in sols)
    wall = sum(s.wall_s for s in sols)
    return {"transcription": label, "start": pre.start.split(";")[0], "build_s": round(build_s, 1), "status": h.status,
            "objective_p_pre": round(pre.objective, 4), "objective_5deg": round(h.final.objective, 4),
            "iterations": iters, "ipopt_wall_s": round(wall, 3), "s_per_iteration": round(wall / iters, 5),
            "min_foot_height_mm": round(1000 * min(s.checks["min_foot_height_m"] for s in sols), 3)}


def evaluation_calls(ocp: GaitOCP) -> dict[str, Callable[[], object]]:
    """IPOPT's nlp_hess_l, nlp_jac_g and nlp_g of ``ocp`` at the kinematic guess, as calls."""
    s = ocp.nlp_solver("warm_near")
    w, b = ocp.initial_guess(ocp.model.p()), ocp.model.theta_for(ocp.model.p())
    lam = np.random.default_rng(0).normal(size=len(ocp.lbg))
    return {"hessian": lambda: s.get_function("nlp_hess_l")(w, b, 1.0, lam),
            "jacobian": lambda: s.get_function("nlp_jac_g")(w, b),
            "constraints": lambda: s.get_function("nlp_g")(w, b)}


def evaluation_ms(ocps: dict[str, GaitOCP], rounds: int = 15, repeats: int = 10) -> dict[str, dict[str, float]]:
    """Median milliseconds per evaluation of each OCP's IPOPT functions, the OCPs taking turns
    round by round (this machine's speed drifts by more than the difference between them)."""
    calls = {label: evaluation_calls(o) for label, o in ocps.items()}
    times: dict[str, dict[str, list[float]]] = {label: {k: [] for k in c} for label, c in calls.items()}
    for _ in range(rounds):
        for label, c in calls.items():
            for name, f in c.items():
                f()
                t = time.perf_counter()
                for _ in range(repeats):
                    f()
                times[label][name].append(1e3 * (time.perf_counter() - t) / repeats)
    return {label: {k: round(statistics.median(v), 3) for k, v in d.items()} for label, d in times.items()}


def first_solve(label: str, exam: Exam, tmp: Path) -> dict[str, object]:
    path = tmp / "patient.json"
    path.write_text(json.dumps(patient_from_exam(exam).to_dict()))
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "service.cli", "solve", str(path), "--json"], cwd=ROOT,
                       capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    out = json.loads(r.stdout) if r.stdout.strip() else {}
    return {"patient": label, "first_solve_wall_s": round(wall, 2), "status": out.get("status", r.stderr[-300:]),
            "build_s": round(out.get("build_s", math.nan), 2), "iterations": out.get("iterations"),
            "min_foot_height_mm": round(1000 * out.get("checks", {}).get("min_foot_height_m", math.nan), 3)}


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        os.environ.setdefault("GAITPLAN_CACHE_DIR", str(Path(d) / "cache"))
        options = {"biorbd": OCPOptions(dynamics="biorbd", contact_projection=False), "chain": OCPOptions(),
                   "chain, finer landing interval": OCPOptions(landing_substeps=8)}
        rows = [transcription(label, o) for label, o in options.items()]
        evaluated = {**options, "chain, unmirrored": OCPOptions(mirror_phases=False)}
        evaluation = evaluation_ms({label: GaitOCP(thesis_patient(), o) for label, o in evaluated.items()})
        new = [first_solve(k, v, Path(d)) for k, v in NEW_PATIENTS.items()]
    print(json.dumps({
        "transcriptions": rows,
        "iteration_ratio": round(rows[1]["s_per_iteration"] / rows[0]["s_per_iteration"], 3),  # type: ignore[operator]
        "landing_iteration_ratio": round(rows[2]["s_per_iteration"] / rows[1]["s_per_iteration"], 3),  # type: ignore[operator]
        "evaluation_ms": evaluation,
        "evaluation_ratio": {k: round(v / evaluation["biorbd"][k], 3) for k, v in evaluation["chain"].items()},
        "landing_evaluation_ratio": {k: round(v / evaluation["chain"][k], 3)
                                     for k, v in evaluation["chain, finer landing interval"].items()},
        "mirror_evaluation_ratio": {k: round(v / evaluation["chain, unmirrored"][k], 3)
                                    for k, v in evaluation["chain"].items()},
        "new_patients": new,
        "max_first_solve_wall_s": max(r["first_solve_wall_s"] for r in new),  # type: ignore[type-var]
    }))


if __name__ == "__main__":
    main()
