"""The whole worst-case analysis of the thesis patient (Section 7.2.5); prints one JSON object.

wall_s: pre-op solve from the kinematic guess, homotopy p_pre → p_nom, BOBYQA over Ω_p =
[0°, 10°]², with the compiled solvers already on disk (build_s: loading them; build_cold_s:
compiling them, once per model structure and machine, only with --cold-build).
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

from solver.bilevel.box import Box  # noqa: E402
from solver.bilevel.worst_case import analyse  # noqa: E402
from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.problems.gait7 import OMEGA_DEG, P_NOM_DEG, TABLE_7_6, thesis_patient  # noqa: E402


def main() -> None:
    model = thesis_patient()
    out: dict[str, object] = {"cpu_count": os.cpu_count()}
    with tempfile.TemporaryDirectory() as d:
        if "--cold-build" in sys.argv:
            os.environ["GAITPLAN_CACHE_DIR"] = d
            t = time.perf_counter()
            GaitOCP(model).load_solvers()
            out["build_cold_s"] = round(time.perf_counter() - t, 2)
        t = time.perf_counter()
        ocp = GaitOCP(model)
        ocp.load_solvers()
        out["build_s"] = round(time.perf_counter() - t, 2)
        box = Box(tuple(math.radians(lo) for lo, _ in OMEGA_DEG), tuple(math.radians(hi) for _, hi in OMEGA_DEG))
        t = time.perf_counter()
        stages: dict[str, float] = {}

        def progress(ev: dict) -> None:
            stages.setdefault(ev["stage"] + "_first_s", round(time.perf_counter() - t, 2))

        r = analyse(ocp, box, "worst_case", tuple(math.radians(v) for v in P_NOM_DEG), progress=progress)
        wall = time.perf_counter() - t
    s = r.summary()
    out |= {
        "wall_s": round(wall, 2),
        "total_with_build_s": round(wall + float(out["build_s"]), 2),
        "status": s["status"],
        "p_worst_deg": s["p_worst_deg"],
        "phi_worst": s["phi_worst"],
        "phi_worst_thesis": TABLE_7_6[10.0][2],
        "phi_preop": s["phi_preop"],
        "phi_nominal": s["phi_nominal"],
        "verdict": s["verdict"],
        "lower_level_solves": s["lower_level_solves"],
        "upper_level_evaluations": s["upper_level_evaluations"],
        "homotopy_solves": s["homotopy_solves"],
        "approach_solves": s["approach_solves"],
        "preop_s": round(r.preop.wall_s, 2) if r.preop else None,
        "preop_iterations": r.preop.iterations if r.preop else None,
        "bobyqa_iterations": sum(e["iterations"] for e in s["evaluations"]),
        "stage_starts_s": stages,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
