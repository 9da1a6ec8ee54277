"""Classical robust approach (6.1)–(6.2), (6.7) for the gait, compared with the Training Approach.

Prop. 6.2: the classical worst case is never better than the Training Approach's (max-min ≤
min-max). The classical problem is solved at the vertices of Ω_p (plus optional samples), from
g(p) at the Training Approach's worst vertex; its feasible set may be empty (Fig. 6.4).
"""

from __future__ import annotations

import time
from typing import cast

import numpy as np

from ..homotopy.continuation import Progress
from ..model.parameters import to_units
from ..ocp.classical_gait_ocp import ClassicalGaitOCP
from ..ocp.gait_ocp import GaitOCP
from ..ocp.solution import GaitSolution
from ..summaries import ClassicalSummary, TrainingSummary
from .box import Box
from .worst_case import GaitAnalysis, analyse, box_units


def scenarios_for(box: Box, samples: int = 0, seed: int = 0) -> list[tuple[float, ...]]:
    """The vertices of Ω_p (distinct ones), then ``samples`` uniform random interior points."""
    if not isinstance(samples, int) or samples < 0:
        raise ValueError(f"samples: must be a non-negative integer, got {samples!r}")
    out: list[tuple[float, ...]] = []
    for c in box.corners():
        if c not in out:
            out.append(c)
    rng = np.random.default_rng(seed)
    for _ in range(samples):
        out.append(tuple(float(v) for v in rng.uniform(box.lower, box.upper)))
    return out


def classical(
    ocp: GaitOCP,
    box: Box,
    nominal: tuple[float, ...],
    samples: int = 0,
    preop: GaitSolution | None = None,
    training: GaitAnalysis | None = None,
    progress: Progress | None = None,
    shared_initial_state: bool = False,
    method: str = "auto",
) -> ClassicalSummary:
    """(6.7) over Ω_p = ``box`` and the gap to the Training Approach's worst case (found by the
    upper level ``method`` unless ``training`` is given); JSON-ready."""
    t0 = time.perf_counter()
    scen = scenarios_for(box, samples)
    if training is None:
        training = analyse(ocp, box, "worst_case", nominal, preop=preop, progress=progress, method=method)
    t = training.summary()
    out: ClassicalSummary = {
        "analysis": "classical", "status": "failed", "reason": f"Training Approach failed: {training.reason}",
        "parameters": list(ocp.model.parameters),
        "box_deg": box_units(ocp.model.parameters, box), "p_nominal_deg": to_units(ocp.model.parameters, nominal),
        "training": cast(TrainingSummary, {k: v for k, v in t.items()
                                           if k in ("status", "reason", "p_worst_deg", "phi_worst", "phi_preop",
                                                    "phi_nominal", "lower_level_solves", "lower_level_failures",
                                                    "homotopy_solves",
                                                    "verdict", "method")}),
        "feasible": None, "wall_s": 0.0,
    }
    if training.status != "success" or training.result is None:
        out["wall_s"] = time.perf_counter() - t0
        return out
    if progress:
        progress({"stage": "classical", "message": f"classical robust OCP over {len(scen)} scenarios"})
    res = ClassicalGaitOCP(ocp, len(scen), shared_initial_state).solve(scen, training.result)
    ok = res.status == "success"
    out |= {
        "status": "success" if res.status in ("success", "infeasible") else "failed", "reason": res.reason,
        "feasible": res.feasible, "scenarios_deg": res.scenarios_deg, "objective": res.objective if ok else None,
        "T1": res.T1 if ok else None, "T2": res.T2 if ok else None, "iterations": res.iterations,
        "max_constraint_violation": res.max_constraint_violation, "shared_initial_state": shared_initial_state,
    }
    out["phi_classical"] = res.objective if res.status == "success" else None
    out["phi_training_worst"] = training.phi_result
    if res.status == "success":
        gap = res.objective - training.phi_result
        out["gap_to_training"] = gap
        # Prop. 6.2 holds for global solutions; a negative gap means a local solution on one side.
        out["prop_6_2_holds"] = gap >= -ocp.options.tol
    out["wall_s"] = time.perf_counter() - t0
    return out
