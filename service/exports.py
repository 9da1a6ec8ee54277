"""Solutions as CSV: one row per shooting node, both phases on one time axis."""

from __future__ import annotations

import csv
import io

from solver.ocp.solution import CONTROL_NAMES, PASSIVE_NAMES, STATE_NAMES, GaitSolution


def solution_csv(sol: GaitSolution) -> str:
    """time_s, phase, stance, the 14 states (7.15), 4 controls, λ_x/λ_y in N, 4 passive torques."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time_s", "phase", "stance", *STATE_NAMES, *CONTROL_NAMES, "lambda_x_N", "lambda_y_N", *PASSIVE_NAMES])
    for k, ph in enumerate(sol.phases, start=1):
        for t, x, u, lam, pas in zip(ph.t, ph.x, ph.u, ph.ground_reaction, ph.passive, strict=True):
            w.writerow([f"{t:.6g}", k, ph.stance, *(f"{v:.9g}" for v in (*x, *u, *lam, *pas))])
    return buf.getvalue()
