"""A cold start on a coarser grid, then the real grid from its gait, against the real grid's own
cold start; prints one JSON object (docs/sensitivity.md, "Coarse to fine").

Per patient (the thesis patient and two of its ±20 % variations, ``gait7.VARIATIONS``) and coarse grid (1 and 2 RK4
substeps instead of 4: the same variables, less work per iteration): the coarse cold start
(``solve_from_guess``, every attempt), then (7.32) on the real grid from the coarse gait's
primal point with the cold and the warm option sets; iterations, seconds, φ and whether each gait
converged and passed the physical checks. ``total_iterations`` adds coarse and fine; the question
is whether it, or its time, beats ``fine_cold``. Compiles the two coarse grids' solvers on first
run (about a minute each).
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.ocp.options import OCPOptions  # noqa: E402
from solver.ocp.solution import GaitSolution  # noqa: E402
from solver.problems.gait7 import thesis_patient, varied  # noqa: E402

COARSE_SUBSTEPS = (1, 2)
PATIENTS = ("thesis", "lighter", "longer")


@dataclass
class Solve:
    iterations: int
    wall_s: float
    passed: bool
    """Converged, and every physical check passed."""
    phi: float

    @classmethod
    def of(cls, sol: GaitSolution) -> Solve:
        return cls(sol.iterations, round(sol.wall_s, 2), sol.success, round(sol.objective, 5))


def main() -> None:
    out: dict[str, object] = {}
    runs: dict[str, dict[str, object]] = {}
    for label in PATIENTS:
        model = thesis_patient() if label == "thesis" else varied(label)
        p = model.p()
        fine = GaitOCP(model)
        fine.load_solvers()
        ref = Solve.of(fine.solve_from_guess(p))
        row: dict[str, object] = {"fine_cold": asdict(ref)}
        for sub in COARSE_SUBSTEPS:
            coarse = GaitOCP(model, OCPOptions(substeps=sub))
            c = coarse.solve_from_guess(p)
            fines = {kind: Solve.of(fine.solve(p, np.asarray(c.w), kind=kind)) for kind in ("cold", "warm")}
            best = min(fines.values(), key=lambda s: (not s.passed, s.iterations))
            row[f"substeps_{sub}"] = {"coarse": asdict(Solve.of(c)),
                                      **{f"fine_{k}": asdict(v) for k, v in fines.items()},
                                      "total_iterations": c.iterations + best.iterations,
                                      "total_wall_s": round(c.wall_s + best.wall_s, 2)}
        runs[label] = row
    thesis = runs["thesis"]
    out["thesis_fine_cold_iterations"] = thesis["fine_cold"]["iterations"]  # type: ignore[index]
    for sub in COARSE_SUBSTEPS:
        out[f"thesis_coarse_{sub}_total_iterations"] = thesis[f"substeps_{sub}"]["total_iterations"]  # type: ignore[index]
    out["patients"] = runs
    print(json.dumps(out))


if __name__ == "__main__":
    main()
