"""The patient's gait g(p): the solution reached by continuation from the pre-operative gait.

Cold starts at small p land in worse local minima (docs/model_choices.md), so solving a patient at p is:
solve p_pre (``solve_preop``: from a stored solution, a similar patient's or a reference gait, or
the kinematic guess), then homotopy to p
(Assumption 6.4). The nominal prediction of Section 4.2 is g(p_nom).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import cast

from ..ocp.gait_ocp import GaitOCP
from ..ocp.solution import GaitSolution
from ..summaries import PredictionSummary
from . import reference_gaits
from .between_patients import acting, from_patient, nearest_patient, theta_distance
from .continuation import HomotopyResult, Progress, homotopy, steps_for


def solve_preop(ocp: GaitOCP, stored: GaitSolution | None = None, progress: Progress | None = None,
                others: list[GaitSolution] | None = None) -> GaitSolution:
    """g(p_pre): from ``stored`` if given (warm); else by homotopy in θ (``between_patients``)
    from the nearest of ``others`` (other patients' solutions of this topology) and the shipped
    reference gaits (``reference_gaits``): beyond ``RADIUS`` first in one solve (where it fails, it
    fails at once or within ``warm_max_iter``), within ``STEPS_RADIUS`` in steps; else, or where
    that fails, from the kinematic guess. ``start`` of the result says which; ``iterations``
    count every attempt."""
    p_pre = ocp.model.p()
    if progress:
        progress({"stage": "preop", "message": "solving the pre-operative gait"})
    if stored is not None:
        return _said(ocp.solve(p_pre, stored), progress)
    tried: list[GaitSolution] = []
    neighbour = nearest_patient(ocp, [*(others or []), *reference_gaits.load()])
    if neighbour is not None:
        d = theta_distance(neighbour.theta, ocp.model.theta(), acting(ocp.topology.passive))
        if d > reference_gaits.RADIUS:
            tried.append(from_patient(ocp, neighbour, progress, one_solve=True))
        if d <= reference_gaits.STEPS_RADIUS and not (tried and tried[-1].success):
            tried.append(from_patient(ocp, neighbour, progress))
    if tried and tried[-1].success:
        sol = tried[-1]
        sol.iterations = sum(t.iterations for t in tried)
        return _said(sol, progress)
    if tried:
        before = "; ".join(t.reason for t in tried)
        if progress:
            progress({"stage": "preop", "message": f"from the kinematic guess, after {before}"[:500]})
    sol = ocp.solve_from_guess(p_pre)
    if tried:
        sol.start = f"{sol.start}, after {before}"[:500]
        sol.iterations += sum(t.iterations for t in tried)
        sol.wall_s += sum(t.wall_s for t in tried)
        if not sol.success:
            sol.reason = f"{sol.reason} (before it: {before})"[:500]
    return _said(sol, progress)


def _said(sol: GaitSolution, progress: Progress | None) -> GaitSolution:
    if progress:
        progress({"stage": "preop", "message": f"pre-operative gait: {sol.status}, φ = {sol.objective:.4f} "
                  f"(start: {sol.start})"})
    return sol


def solve_cold(ocp: GaitOCP, p: list[float] | tuple[float, ...]) -> GaitSolution:
    """(7.32) at p from the kinematic guess alone, for comparison with g(p)."""
    return ocp.solve_from_guess(p)


@dataclass
class Prediction:
    """Nominal prediction: pre-operative gait, the homotopy, and g(p_nom)."""

    preop: GaitSolution
    nominal: GaitSolution
    homotopy: HomotopyResult | None
    wall_s: float

    @property
    def status(self) -> str:
        return self.nominal.status if self.preop.success else "failed"

    @property
    def reason(self) -> str:
        if not self.preop.success:
            return f"pre-operative solve failed: {self.preop.reason}"
        if self.homotopy is not None and self.homotopy.status != "success":
            return self.homotopy.reason
        return self.nominal.reason

    def summary(self) -> PredictionSummary:
        return cast(PredictionSummary, {
            **self.nominal.summary(),
            "status": self.status,
            "reason": self.reason,
            "preop": self.preop.summary(),
            "homotopy": self.homotopy.summary() if self.homotopy else None,
            "homotopy_solves": self.homotopy.solves if self.homotopy else 0,
            "wall_s": self.wall_s,
        })


def gait_at(
    ocp: GaitOCP,
    p: list[float] | tuple[float, ...],
    preop: GaitSolution | None = None,
    steps: int | None = None,
    progress: Progress | None = None,
) -> Prediction:
    """g(p) by homotopy from g(p_pre) in ``steps`` steps (default: none larger than 4°)."""
    t0 = time.perf_counter()
    ocp.model.with_p(tuple(p))
    if preop is None:
        preop = solve_preop(ocp, progress=progress)
    if not preop.success:
        return Prediction(preop=preop, nominal=preop, homotopy=None, wall_s=time.perf_counter() - t0)
    if all(math.isclose(a, b, abs_tol=1e-12) for a, b in zip(preop.p, p, strict=True)):
        return Prediction(preop=preop, nominal=preop, homotopy=None, wall_s=time.perf_counter() - t0)
    n = steps if steps is not None else steps_for(preop.p, p, ocp.p_step)
    h = homotopy(ocp, preop, p, n, progress=progress)
    return Prediction(preop=preop, nominal=h.final, homotopy=h, wall_s=time.perf_counter() - t0)
