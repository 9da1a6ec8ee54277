"""Training Approach (6.11) and classical approach (6.10) on the rocket car, numerically.

Training: BOBYQA over Ω_p = [p_l, p_u] on the numerical solution of (6.9), warm-started from
the nearest p. Classical: one T and one control for the scenarios at the vertices of Ω_p (plus
optional samples); for (6.9) the state is affine in p, so the vertices decide feasibility.
Each answer carries the closed form of Section 6.3.2 beside it.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..bilevel.assessment import OBJECTIVE
from ..bilevel.box import Box
from ..bilevel.solved_points import SolvedPoints
from ..bilevel.training import search
from .rocket_car import RocketCar, check_box, t_classical, t_nominal, t_training

APPROACHES = ("nominal", "training", "classical")


def analyse_rocket_car(
    p_lower: float, p_upper: float, approach: str = "training", n_intervals: int = 64,
    samples: int = 0, p_nominal: float | None = None,
) -> dict[str, Any]:
    """Worst-case T over Ω_p = [p_l, p_u] by ``approach``; JSON-ready, with the closed form."""
    check_box(p_lower, p_upper)
    if approach not in APPROACHES:
        raise ValueError(f"approach: expected one of {', '.join(APPROACHES)}, got {approach!r}")
    if not isinstance(samples, int) or samples < 0:
        raise ValueError(f"samples: must be a non-negative integer, got {samples!r}")
    p_nom = 0.5 * (p_lower + p_upper) if p_nominal is None else float(p_nominal)
    if not p_lower <= p_nom <= p_upper:
        raise ValueError(f"nominal: {p_nom} lies outside [{p_lower}, {p_upper}]")
    t0 = time.perf_counter()
    out: dict[str, Any] = {"approach": approach, "lower": p_lower, "upper": p_upper}
    if approach == "nominal":
        s = RocketCar(n_intervals).solve(p_nom)
        out |= {"feasible": s.success, "T": s.T if s.success else None, "p_worst": None, "p": p_nom,
                "T_closed_form": t_nominal(p_nom), "status": s.status, "reason": s.reason,
                "lower_level_solves": 1}
    elif approach == "training":
        car = RocketCar(n_intervals)
        start = car.solve(p_nom)
        if not start.success:
            out |= {"feasible": False, "T": None, "p_worst": None, "status": "failed", "reason": start.reason,
                    "lower_level_solves": 1, "lower_level_failures": 1}
        else:
            points = SolvedPoints(car, [start], max_step=None)
            res = search(points, OBJECTIVE, Box((p_lower,), (p_upper,)), (p_nom,), maximise=True)
            out |= {
                "feasible": res.status == "success", "T": res.value_best if res.status == "success" else None,
                "p_worst": res.p_best[0], "T_closed_form": t_training(p_lower, p_upper),
                "p_worst_closed_form": p_upper, "status": res.status, "reason": res.reason,
                "lower_level_solves": res.lower_level_solves + 1,
                "lower_level_failures": res.unreached,
                "evaluations": [{"p": e["p"][0], "T": e["value"], "status": e["status"]} for e in res.evaluations],
            }
    else:
        scen = [p_lower, p_upper] if p_upper > p_lower else [p_lower]
        scen += list(np.linspace(p_lower, p_upper, samples + 2)[1:-1])
        car = RocketCar(n_intervals, scenarios=len(scen))
        s = car.solve(scen)
        closed = t_classical(p_lower, p_upper)
        out |= {
            "feasible": s.success, "T": s.T if s.success else None,
            "p_worst": None, "scenarios": scen, "status": s.status, "reason": s.reason,
            "T_closed_form": closed, "lower_level_solves": 1,
            "feasible_closed_form": closed is not None,
        }
        if s.success:
            # Every p in Ω_p is a worst case of (6.10): T does not depend on p.
            out["p_worst"] = p_upper
            # Prop. 6.2: classical ≥ training; the training value here is (6.9) solved at p_u.
            out["gap_to_training"] = s.T - RocketCar(n_intervals).solve(p_upper).T
            if closed is not None:  # else the numerical solve found what the closed form rules out
                out["gap_closed_form"] = closed - t_training(p_lower, p_upper)
    out["wall_s"] = time.perf_counter() - t0
    return out
