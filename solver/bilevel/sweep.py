"""φ(g(p)) over a grid of Ω_p (Fig. 7.13), each point warm-started from its neighbour.

The grid is walked in boustrophedon order, so consecutive points are neighbours and every
solve is a short continuation step (Assumption 6.4). A point whose lower level cannot be
reached stays in the answer as failed, with the reason: a dropped point could hide the worst.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from typing import Any

from ..homotopy.continuation import Progress
from .assessment import Assessment
from .box import Box
from .solved_points import LowerLevelFailure, SolvedPoints


@dataclass
class SweepPoint:
    index: int
    """Position in the grid's walk (Box.grid order)."""
    p: list[float]
    value: float
    objective: float
    status: str
    reason: str
    route: str
    iterations: int
    wall_s: float

    def summary(self, to_user: Callable[[list[float]], list[float]] = list) -> dict[str, Any]:
        return {**asdict(self), "p": to_user(self.p)}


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
            "points": [q.summary(to_user) for q in self.points],
        }


def walk(n: int, k: int, parts: int) -> list[list[int]]:
    """The runs of grid indices part k visits, in order. range(n) is cut into K equal segments;
    part k walks its own segment forward — the single walk's direction, so each point is warm-
    started from the same side as in one part — and then the other segments backward from their
    ends (k + 1, k + 2, … mod K), taking what their own parts have not reached. Each run stops at
    the first point another part has claimed."""
    if not (isinstance(parts, int) and parts >= 1 and isinstance(k, int) and 0 <= k < parts):
        raise ValueError(f"parts: need 0 ≤ k < parts, got k={k}, parts={parts}")
    segments = [range((n * j) // parts, (n * (j + 1)) // parts) for j in range(parts)]
    others = [list(reversed(segments[(k + m) % parts])) for m in range(1, parts)]
    return [run for run in [list(segments[k]), *others] if run]


def _claimed(runs: list[list[int]], claim: Callable[[int], bool] | None) -> Iterator[int]:
    """The points of each run up to the first that ``claim`` refuses."""
    for run in runs:
        for i in run:
            if claim is not None and not claim(i):
                break
            yield i


def sweep(
    points: SolvedPoints,
    assessment: Assessment,
    box: Box,
    per_axis: int,
    progress: Progress | None = None,
    cancelled: Callable[[], bool] | None = None,
    part: tuple[int, int] = (0, 1),
    claim: Callable[[int], bool] | None = None,
    on_point: Callable[[SweepPoint], None] | None = None,
) -> SweepResult:
    """Solve the lower level at each grid point of ``box`` (``per_axis`` points per axis).
    ``part = (k, K)``: only part k's ``walk``, as long as ``claim(index)`` grants each point
    (the claims of the K parts must exclude each other); ``on_point`` gets each answer."""
    t0 = time.perf_counter()
    grid = box.grid(per_axis)
    runs = walk(len(grid), *part)
    if part[1] > 1 and claim is None:
        raise ValueError("claim: a sweep in parts needs claim(index), so that two parts never solve one point")
    out: list[SweepPoint] = []
    failures: list[str] = []
    sols: list[Any] = []
    for i in _claimed(runs, claim):
        p = grid[i]
        if cancelled and cancelled():
            return SweepResult("cancelled", "cancelled", assessment.describe(), per_axis, out, sols,
                               time.perf_counter() - t0)
        t = time.perf_counter()
        try:
            r = points.reach(p)
            s = r.solution
            q = SweepPoint(i, list(p), assessment.value(s), float(s.objective), s.status, s.reason, r.route,
                           int(s.iterations), time.perf_counter() - t)
            sols.append(s)
        except LowerLevelFailure as e:
            q = SweepPoint(i, list(p), math.nan, math.nan, "failed", e.reason, "failed", 0, time.perf_counter() - t)
            failures.append(f"p = {list(p)}: {e.reason}")
        out.append(q)
        if on_point:
            on_point(q)
        if progress:
            where = (f"sweep point {len(out)}/{len(grid)}" if part[1] == 1
                     else f"grid point {i + 1}/{len(grid)} ({len(out)} in this part)")
            progress({
                "stage": "sweep", "point": len(out), "index": i, "points": len(grid), "p": list(p),
                "value": q.value, "message": f"{where}: {assessment.name} = {q.value:.5g}",
            })
    status = "success" if not failures else "failed"
    reason = "" if not failures else f"{len(failures)} of {len(out)} points failed; first: {failures[0]}"
    return SweepResult(status, reason, assessment.describe(), per_axis, out, sols, time.perf_counter() - t0)
