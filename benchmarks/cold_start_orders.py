"""Every cold start ``solve_from_guess`` could begin with, on the thesis patient, its six ±20 %
variations (``gait7.VARIATIONS``) and four children of 19–60 kg; prints one JSON object.

A start is one guess of ``initial_guess.VARIANTS`` and three more (duration × 0.9, 1.1, lift
× 1.5) with the adaptive or the monotone barrier (``GaitOCP.solver_options`` 'cold' and
'cold_monotone'): per patient and start, IPOPT's iterations, whether the gait converged and passed
every physical check, and φ. ``best_for_every_patient`` names the starts that pass for all of
them (the question: is there a better first attempt than today's?); ``thesis_default_iterations``
is today's order for the thesis patient (what ``solve_from_guess`` takes), and
``thesis_fewest_passing`` the fewest iterations of any single passing start. About 25 minutes.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.model.anthropometry import exam_for, patient_from_exam  # noqa: E402
from solver.model.patient import PatientModel  # noqa: E402
from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.ocp.initial_guess import VARIANTS  # noqa: E402
from solver.problems.gait7 import VARIATIONS, thesis_patient, varied  # noqa: E402

CHILDREN = ((24.0, 1.2, (10.0, 25.0)), (43.0, 1.5, (20.0, 5.0)), (60.0, 1.8, (28.0, 28.0)), (19.0, 1.1, (0.0, 12.0)))
"""(body mass kg, height m, knee contractures left/right °)."""
GUESSES = (*VARIANTS, (1.0, 1.5), (0.9, 1.0), (1.1, 1.0))
KINDS = ("cold", "cold_monotone")


@dataclass
class Attempt:
    iterations: int
    passed: bool
    """Converged, and every physical check passed."""
    phi: float


def patients() -> dict[str, PatientModel]:
    out = {"thesis": thesis_patient()}
    out |= {label: varied(label) for label in VARIATIONS}
    for mass, height, knees in CHILDREN:
        out[f"{mass:g} kg"] = patient_from_exam(exam_for(mass, height, knees, age_years=1 + (height - 0.75) / 0.06,
                                                         name=f"{mass:g} kg"))
    return out


def main() -> None:
    rows: dict[str, dict[str, Attempt]] = {}
    for name, model in patients().items():
        ocp = GaitOCP(model)
        rows[name] = {}
        for duration, lift in GUESSES:
            w0 = ocp.initial_guess(model.p(), duration, lift)
            for kind in KINDS:
                sol = ocp.solve(model.p(), w0, kind=kind)
                rows[name][f"duration {duration:g}, lift {lift:g}, {kind}"] = Attempt(
                    sol.iterations, sol.success, round(sol.objective, 5))
        print(name, file=sys.stderr, flush=True)
    starts = list(next(iter(rows.values())))
    thesis = rows["thesis"]
    first, second = (thesis[f"duration 1, lift 1, {k}"] for k in KINDS)
    print(json.dumps({
        "patients": list(rows), "starts": {n: {k: asdict(a) for k, a in r.items()} for n, r in rows.items()},
        "best_for_every_patient": [s for s in starts if all(r[s].passed for r in rows.values())],
        "thesis_default_iterations": first.iterations + (0 if first.passed else second.iterations),
        "thesis_fewest_passing": min(a.iterations for a in thesis.values() if a.passed),
    }))


if __name__ == "__main__":
    main()
