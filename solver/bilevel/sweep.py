"""φ(g(p)) over a grid of Ω_p (Fig. 7.13), each point warm-started from its neighbour.

The grid is walked in boustrophedon order, so consecutive points are neighbours and every
solve is a short continuation step (Assumption 6.4). A point whose lower level cannot be
reached stays in the answer as failed, with the reason: a dropped point could hide the worst.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

from ..homotopy.continuation import Progress
from .assessment import Assessment
from .box import Box
from .solved_points import LowerLevelFailure, SolvedPoints


@dataclass
class SweepPoint:
    p: list[float]
    value: float
    objective: float
    status: str
    reason: str
    route: str
    iterations: int
    wall_s: float


@dataclass
class SweepResult:
    status: str
    reason: str
    assessment: dict[str, Any]
    points_per_axis: int
    points: list[SweepPoint]
    solutions: list[Any]
    wall_s: float
    phi_preop: float = math.nan
    homotopy_solves: int = 0

    def worst(self, higher_is_worse: bool) -> SweepPoint | None:
        ok = [q for q in self.points if q.status == "success"]
        if not ok:
            return None
        return (max if higher_is_worse else min)(ok, key=lambda q: q.value)

    def summary(self, to_user: Callable[[list[float]], list[float]] = list) -> dict[str, Any]:
        w = self.worst(self.assessment["worse"] == "higher")
        return {
            "status": self.status, "reason": self.reason, "assessment": self.assessment,
            "points_per_axis": self.points_per_axis, "wall_s": self.wall_s,
            "phi_preop": self.phi_preop, "homotopy_solves": self.homotopy_solves,
            "worst": None if w is None else {"p": to_user(w.p), "value": w.value},
            "points": [{**asdict(q), "p": to_user(q.p)} for q in self.points],
        }


def piece(n: int, k: int, parts: int) -> tuple[int, int]:
    """[lo, hi) of the k-th of ``parts`` contiguous, nearly equal pieces of range(n)."""
    if not (isinstance(parts, int) and parts >= 1 and 0 <= k < parts):
        raise ValueError(f"parts: need 0 ≤ k < parts, got k={k}, parts={parts}")
    return (n * k) // parts, (n * (k + 1)) // parts


def sweep(
    points: SolvedPoints,
    assessment: Assessment,
    box: Box,
    per_axis: int,
    progress: Progress | None = None,
    cancelled: Callable[[], bool] | None = None,
    part: tuple[int, int] = (0, 1),
) -> SweepResult:
    """Solve the lower level at each grid point of ``box`` (``per_axis`` points per axis);
    ``part = (k, K)``: only the k-th of K contiguous pieces of the walk (for K workers)."""
    t0 = time.perf_counter()
    grid = box.grid(per_axis)
    lo, hi = piece(len(grid), *part)
    grid = grid[lo:hi]
    out: list[SweepPoint] = []
    failures: list[str] = []
    sols: list[Any] = []
    for k, p in enumerate(grid):
        if cancelled and cancelled():
            return SweepResult("cancelled", "cancelled", assessment.describe(), per_axis, out, sols,
                               time.perf_counter() - t0)
        t = time.perf_counter()
        try:
            r = points.reach(p)
            s = r.solution
            q = SweepPoint(list(p), assessment.value(s), float(s.objective), s.status, s.reason, r.route,
                           int(s.iterations), time.perf_counter() - t)
            sols.append(s)
        except LowerLevelFailure as e:
            q = SweepPoint(list(p), math.nan, math.nan, "failed", e.reason, "failed", 0, time.perf_counter() - t)
            failures.append(f"p = {list(p)}: {e.reason}")
        out.append(q)
        if progress:
            progress({
                "stage": "sweep", "point": k + 1, "points": len(grid), "p": list(p), "value": q.value,
                "message": f"sweep point {k + 1}/{len(grid)}: {assessment.name} = {q.value:.5g}",
            })
    status = "success" if not failures else "failed"
    reason = "" if not failures else f"{len(failures)} of {len(grid)} points failed; first: {failures[0]}"
    return SweepResult(status, reason, assessment.describe(), per_axis, out, sols, time.perf_counter() - t0)
