"""Parameter homotopy p_pre → p_target (Section 6.4, Assumption 6.4).

p_i = p_{i-1} + (p_target − p_pre)/n_s, each OCP warm-started from the solution at p_{i-1}; a
step whose solve fails is halved and retried from the last solution that converged. The primal
start of a full step is a predictor (a predictor–corrector continuation, ``step_start``). Where IPOPT
fails from a predictor, the step is solved again from the last solution itself before it is halved.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..ocp.sensitivity import SENSITIVITY_ERRORS, supports, tangent
from ..ocp.solution import GaitSolution
from ..summaries import HomotopyStep, HomotopySummary, Progress


class ParametricOCP(Protocol):
    """What continuation needs of an OCP: validate a p, and solve at p from a guess."""

    def check_p(self, p: list[float] | tuple[float, ...]) -> object:
        """ValueError unless p is valid (what it returns is not used)."""

    def solve(self, p: list[float] | tuple[float, ...], guess: Any) -> Any: ...

"""Receives events like {"stage": "homotopy", "step": 3, "steps": 8, "p_deg": [...], ...}."""

PAST_A_FOLD = "past a fold"
"""How the ``reason`` of a step that continued past the end of its branch begins."""

MAX_STEP_DEG = 4.0
"""Largest step of an angle that ``gait_at`` takes without an intermediate solve; every
parameter's own is its registry ``homotopy_step`` (``GaitOCP.p_step``)."""


@dataclass
class HomotopyResult:
    status: str
    reason: str
    start: GaitSolution
    final: GaitSolution
    steps: list[HomotopyStep] = field(default_factory=list)
    solutions: list[GaitSolution] = field(default_factory=list)
    """Every converged solution along the path (the cache stores these)."""
    folds: int = 0
    """Steps where the branch ended and the path continued on another (``solve_past_fold``)."""
    wall_s: float = 0.0

    @property
    def solves(self) -> int:
        return len(self.steps)

    def summary(self) -> HomotopySummary:
        return {
            "status": self.status,
            "reason": self.reason,
            "solves": self.solves,
            "folds": self.folds,
            "wall_s": self.wall_s,
            "steps": list(self.steps),
        }


def predicted(current: Any, previous: Any, ratio: float) -> Any:
    """The secant predictor: ``current`` with its primal vector w extrapolated by ``ratio`` times
    the last step, w + ratio·(w − w_prev), its multipliers kept; ``current`` itself where either is
    not a gait solution with a primal vector."""
    if not (isinstance(current, GaitSolution) and isinstance(previous, GaitSolution)
            and current.w and len(previous.w) == len(current.w)):
        return current
    w, w_prev = np.asarray(current.w), np.asarray(previous.w)
    return dataclasses.replace(current, w=(w + ratio * (w - w_prev)).tolist())


def step_start(ocp: Any, current: Any, p: tuple[float, ...], previous: Any = None, ratio: float = 1.0) -> Any:
    """The start of a step from the converged ``current`` to p: of the tangent w* + dw*/dp·Δp
    (where the OCP has exact sensitivities) and the secant through ``previous`` (``ratio`` times
    the last step), the one nearer to (7.32)'s constraints at p (``GaitOCP.infeasibility``);
    ``current`` itself where there is neither. The secant alone overshot where the active set
    changes along the path, the tangent alone near the end of a branch; ``current`` itself, the
    nearest of the three as often as not, reached another local gait more often
    (docs/sensitivity.md, "The start of a step")."""
    secant = predicted(current, previous, ratio) if previous is not None else None
    if not supports(ocp):
        return secant if secant is not None else current
    try:
        starts = [tangent(ocp, current, p)]
    except SENSITIVITY_ERRORS:
        starts = []
    if secant is not None and secant is not current:
        # Clipped to the simple bounds as the tangent is (IPOPT would push it inside anyway).
        starts.append(dataclasses.replace(secant, w=np.clip(secant.w, ocp.lbw, ocp.ubw).tolist()))
    far = [ocp.infeasibility(x.w, p) for x in starts]
    if not starts or min(far) == math.inf:
        return current
    return starts[far.index(min(far))]


def homotopy(
    ocp: ParametricOCP,
    start: GaitSolution,
    p_target: list[float] | tuple[float, ...],
    n_steps: int,
    progress: Progress | None = None,
    max_halvings: int = 4,
) -> HomotopyResult:
    """Continue the solution ``start`` to ``p_target`` (rad) in ``n_steps`` equal steps."""
    if not isinstance(n_steps, int) or n_steps < 1:
        raise ValueError(f"steps: must be a positive integer, got {n_steps!r}")
    if not start.success:
        raise ValueError(f"start: the homotopy needs a converged start solution, got {start.reason}")
    t0 = time.perf_counter()
    p0 = np.asarray(start.p, dtype=float)
    target = np.asarray(p_target, dtype=float)
    ocp.check_p(tuple(target))
    result = HomotopyResult(status="success", reason="", start=start, final=start)
    current, s_done = start, 0.0
    previous: GaitSolution | None = None  # the solution before ``current`` on this branch
    s_previous = 0.0
    delta = 1.0 / n_steps
    step_no = 0
    while s_done < 1.0 - 1e-12:
        halvings = 0
        folded = False
        ds = min(delta, 1.0 - s_done)
        while True:
            p = p0 + (s_done + ds) * (target - p0)
            if halvings > 0:
                guess = current
            else:
                guess = step_start(ocp, current, tuple(p), previous,
                                   ds / (s_done - s_previous) if previous is not None else 1.0)
            sol = ocp.solve(tuple(p), guess)
            if not sol.success and guess is not current:
                first = sol
                sol = ocp.solve(tuple(p), current)
                sol.iterations += first.iterations
                sol.wall_s += first.wall_s
            result.steps.append(
                HomotopyStep(
                    p_deg=list(getattr(sol, "p_deg", [math.degrees(v) for v in p])), status=sol.status,
                    reason=sol.reason,
                    objective=sol.objective, iterations=sol.iterations, wall_s=sol.wall_s,
                    halvings=halvings,
                )
            )
            if sol.success:
                break
            if halvings >= max_halvings and hasattr(ocp, "solve_past_fold"):
                # The branch ends here (a fold, or an active set that changes): the full step from
                # the last converged gait with the full iteration budget, onto the branch beyond.
                p = p0 + (s_done + min(delta, 1.0 - s_done)) * (target - p0)
                sol = ocp.solve_past_fold(tuple(p), current)
                result.steps.append(HomotopyStep(
                    p_deg=list(getattr(sol, "p_deg", [math.degrees(v) for v in p])), status=sol.status,
                    reason=f"{PAST_A_FOLD}: {sol.reason}", objective=sol.objective, iterations=sol.iterations,
                    wall_s=sol.wall_s, halvings=halvings))
                if sol.success:
                    ds = min(delta, 1.0 - s_done)
                    result.folds += 1
                    folded = True
                    break
            if halvings >= max_halvings:
                result.status = "failed"
                result.reason = (
                    f"homotopy step to p = {[round(v, 4) for v in getattr(sol, 'p_deg', p)]} failed after "
                    f"{halvings} halvings: {sol.reason}"
                )
                result.final = sol
                result.wall_s = time.perf_counter() - t0
                return result
            halvings += 1
            ds /= 2
        step_no += 1
        # No secant through a fold: the gait before it is on another branch.
        previous, s_previous = (None, 0.0) if folded else (current, s_done)
        s_done += ds
        current = sol
        result.solutions.append(sol)
        if progress:
            progress({
                "stage": "homotopy", "step": step_no, "steps": n_steps,
                "fraction": s_done, "p_deg": sol.p_deg, "objective": sol.objective,
                "message": f"homotopy step {step_no}/{n_steps}: p = "
                + ", ".join(f"{v:.4g}" for v in sol.p_deg) + f", φ = {sol.objective:.4f}",
            })
    result.final = current
    result.wall_s = time.perf_counter() - t0
    return result


def steps_for(p_from: list[float] | tuple[float, ...], p_to: list[float] | tuple[float, ...],
              p_step: tuple[float, ...] | None = None) -> int:
    """Number of homotopy steps so that no component moves more than its step ``p_step``
    (default ``MAX_STEP_DEG`` for every component, in rad)."""
    step = p_step or (math.radians(MAX_STEP_DEG),) * len(p_from)
    d = max(abs(a - b) / s for a, b, s in zip(p_from, p_to, step, strict=True))
    return max(1, math.ceil(d - 1e-9))
