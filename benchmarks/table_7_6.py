"""Table 7.6 reproduced: g(p) by homotopy from g(p_pre); prints one JSON object."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.homotopy.continuation import homotopy  # noqa: E402
from solver.homotopy.patient_gait import solve_preop  # noqa: E402
from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.problems.gait7 import TABLE_7_6, thesis_patient  # noqa: E402


def row(deg: float, sol) -> dict[str, object]:
    T1, T21, phi = TABLE_7_6[deg]
    return {
        "p_deg": deg, "status": sol.status,
        "objective": round(sol.objective, 4), "objective_thesis": phi,
        "objective_err_pct": round(100 * (sol.objective - phi) / phi, 2),
        "T1": round(sol.T1, 3), "T1_thesis": T1, "T1_err_pct": round(100 * (sol.T1 - T1) / T1, 2),
        "T2_minus_T1": round(sol.T2 - sol.T1, 3), "T2_minus_T1_thesis": T21,
        "T2_minus_T1_err_pct": round(100 * ((sol.T2 - sol.T1) - T21) / T21, 2),
        "checks_passed": sol.checks.get("all_passed"),
        "min_foot_height_mm": round(1000 * sol.checks.get("min_foot_height_m", math.nan), 3),
    }


def main() -> None:
    t0 = time.perf_counter()
    ocp = GaitOCP(thesis_patient())
    current = solve_preop(ocp)
    rows = [row(20.0, current)]
    for deg, steps in ((10.0, 3), (5.0, 2), (0.0, 2)):
        current = homotopy(ocp, current, (math.radians(deg), math.radians(deg)), steps).final
        rows.append(row(deg, current))
    print(json.dumps({"rows": rows, "wall_s": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()
