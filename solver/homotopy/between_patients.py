"""g(p_pre) of a new patient by homotopy in the patient vector θ from a similar patient's gait.

Every patient of one topology shares the NLP (7.32); only θ differs. So a solved patient A
warm-starts a new patient B along θ(s) = θ_A + s (θ_B − θ_A), s = 0 → 1, with no component
moving more than its registry ``homotopy_step`` in one solve (halved where a solve fails). The
intermediate gaits belong to nobody and are not stored; the last solve is B's own NLP at p_pre.
``benchmarks/population.py`` measures the iterations against the kinematic guess.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..model.parameters import JOINTS, THETA
from ..ocp.gait_ocp import GaitOCP
from ..ocp.solution import GaitSolution
from .continuation import Progress

STEPS = np.array([p.step_internal for p in THETA])
REFERENCE_START = "reference gait"
"""How the ``start`` of a shipped reference gait begins (reference_gaits.py)."""


def acting(passive: tuple[bool, ...] | list[bool]) -> np.ndarray:
    """Which θ entries enter the NLP of this topology: not the bounds and stiffnesses of a joint
    without passive reset forces (4.17), nor constants without a homotopy step."""
    off = {f"{j}_{k}" for j, on in zip(JOINTS, passive, strict=True) if not on
           for k in ("lower", "upper", "c_lower", "c_upper")}
    return np.array([p.name not in off and p.homotopy_step > 0 for p in THETA])


def theta_distance(a: list[float] | np.ndarray, b: list[float] | np.ndarray,
                   mask: np.ndarray | None = None) -> float:
    """Largest change of any patient constant that acts (``mask``), in its homotopy step; inf
    for vectors of another length (another registry)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != STEPS.shape or b.shape != STEPS.shape:
        return math.inf
    m = acting([True] * len(JOINTS)) if mask is None else mask
    return float(np.max(np.abs(a - b)[m] / STEPS[m]))


def nearest_patient(ocp: GaitOCP, candidates: list[GaitSolution]) -> GaitSolution | None:
    """The converged solution of this topology whose θ is nearest to the patient's own."""
    own, mask = ocp.model.theta(), acting(ocp.topology.passive)
    usable = [c for c in candidates if c.success and len(c.theta) == len(own) and len(c.w) == ocp.layout.size
              and c.topology == ocp.topology_family]
    return min(usable, key=lambda c: theta_distance(c.theta, own, mask), default=None)


def from_patient(ocp: GaitOCP, source: GaitSolution, progress: Progress | None = None,
                 max_halvings: int = 3, one_solve: bool = False) -> GaitSolution:
    """g(p_pre) of ``ocp.model`` by homotopy in θ from ``source`` (another patient's solution of
    this topology), in steps of at most each constant's ``homotopy_step``, halved where a solve
    fails; ``one_solve``: the whole way in one solve (the patient's own NLP warm-started from
    ``source``), for a source too far for steps. The result's ``start`` names the path,
    ``iterations`` and ``wall_s`` are the whole path's, failed solves included."""
    t0 = time.perf_counter()
    p_pre = ocp.model.p()
    theta_b, mask = ocp.model.theta(), acting(ocp.topology.passive)
    # Constants that do not act are the new patient's from the start.
    theta_a = np.where(mask, np.asarray(source.theta, dtype=float), theta_b)
    n = 1 if one_solve else max(1, math.ceil(theta_distance(theta_a, theta_b, mask) - 1e-9))
    origin = source.start if source.start.startswith(REFERENCE_START) else "a similar patient"
    current, s_done, iterations, solves = source, 0.0, 0, 0
    ds = 1.0 / n
    if progress:
        progress({"stage": "patient_homotopy", "fraction": 0.0,
                  "message": f"from {origin}: {'in one solve' if one_solve else f'{n} steps'}"})
    while s_done < 1.0 - 1e-12:
        step = min(ds, 1.0 - s_done)
        for halving in range(max_halvings + 1):
            s = s_done + step
            last = s >= 1.0 - 1e-12
            theta = None if last else theta_a + s * (theta_b - theta_a)
            # The "warm_patient" option set throughout: "warm_near" trusts only a quarter of a step.
            sol = ocp.solve(p_pre, current, kind="warm_patient", theta=theta)
            iterations += sol.iterations
            solves += 1
            if sol.success:
                break
            if halving == max_halvings or one_solve:
                where = "in one solve" if one_solve else f"at s = {s:.3f} after {halving} halvings"
                sol.reason = f"homotopy between patients failed {where}: {sol.reason}"
                sol.iterations, sol.wall_s = iterations, time.perf_counter() - t0
                return sol
            step /= 2
        s_done, current = s_done + step, sol
        if progress:
            progress({"stage": "patient_homotopy", "fraction": s_done, "objective": sol.objective,
                      "message": f"from {origin}: {100 * s_done:.0f} % of the way, φ = {sol.objective:.4f}"})
    current.iterations, current.wall_s = iterations, time.perf_counter() - t0
    current.start = (f"patient homotopy in one solve from {origin}" if one_solve
                     else f"patient homotopy ({solves} solve{'s' if solves > 1 else ''}) from {origin}")
    return current
