"""φ(g(p)) over a grid of Ω_p (Fig. 7.13), each point warm-started from its neighbour.

The grid is walked in boustrophedon order, so consecutive points are neighbours and every
solve is a short continuation step (Assumption 6.4). A point whose lower level cannot be
reached stays in the answer as failed, with the reason: a dropped point could hide the worst.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from ..homotopy.continuation import Progress
from ..summaries import AssessmentSummary, ProgressEvent, SweepPoint, SweepSummary
from .assessment import Assessment
from .box import Box
from .solved_points import LowerLevelFailure, SolvedPoints


def in_units(q: SweepPoint, to_user: Callable[[list[float]], list[float]] = list) -> SweepPoint:
    """The point with p in the parameters' units (``to_user``)."""
    return {**q, "p": to_user(q["p"])}


@dataclass
class SweepResult:
    status: str
    reason: str
    assessment: AssessmentSummary
    points_per_axis: int
    points: list[SweepPoint]
    solutions: list[Any]
    wall_s: float
    phi_preop: float = math.nan
    homotopy_solves: int = 0

    def worst(self, higher_is_worse: bool) -> SweepPoint | None:
        ok = [q for q in self.points if q["status"] == "success"]
        if not ok:
            return None
        return (max if higher_is_worse else min)(ok, key=lambda q: q["value"])

    def summary(self, to_user: Callable[[list[float]], list[float]] = list) -> SweepSummary:
        w = self.worst(self.assessment["worse"] == "higher")
        return {
            "status": self.status, "reason": self.reason, "assessment": self.assessment,
            "points_per_axis": self.points_per_axis, "wall_s": self.wall_s,
            "phi_preop": self.phi_preop, "homotopy_solves": self.homotopy_solves,
            "worst": None if w is None else {"p": to_user(w["p"]), "value": w["value"]},
            "points": [in_units(q, to_user) for q in self.points],
        }


def walk(n: int, k: int, parts: int, claim: Callable[[int], bool] | None = None) -> Iterator[int]:
    """The grid indices part k of K solves, in order, each as ``claim(index)`` grants it (claims
    exclude each other across parts, and grant again what the part already holds).

    range(n) is cut into K equal segments. Part k walks its own forward — the single walk's
    direction, so every point is warm-started from the same side as in one part — and then the
    others, k + 1, k + 2, … mod K: forward from the start if that is still free (its part has not
    begun; with fewer workers than parts, one part thus walks the whole grid as one would), else
    backward from the end, taking what its part has not reached. A run ends at the first point
    refused. Last, any point not yet taken: parts begun under another walk (a job redelivered
    across an upgrade) still cover the grid."""
    if not (isinstance(parts, int) and parts >= 1 and isinstance(k, int) and 0 <= k < parts):
        raise ValueError(f"parts: need 0 ≤ k < parts, got k={k}, parts={parts}")
    grant = claim or (lambda _: True)
    segments = [range((n * j) // parts, (n * (j + 1)) // parts) for j in range(parts)]
    taken: set[int] = set()
    for m in range(parts):
        seg = segments[(k + m) % parts]
        if not seg:
            continue
        for i in seg if m == 0 or grant(seg[0]) else reversed(seg):
            if not grant(i):
                break
            taken.add(i)
            yield i
    for i in range(n):
        if i not in taken and grant(i):
            taken.add(i)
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
    ``part = (k, K)``: only part k's ``walk``, the points ``claim(index)`` grants (the claims of
    the K parts must exclude each other); ``on_point`` gets each answer."""
    t0 = time.perf_counter()
    grid = box.grid(per_axis)
    if part[1] > 1 and claim is None:
        raise ValueError("claim: a sweep in parts needs claim(index), so that two parts never solve one point")

    stopped = False

    def grant(i: int) -> bool:  # once cancelled, nothing more is claimed
        nonlocal stopped
        stopped = stopped or bool(cancelled and cancelled())
        return not stopped and (claim is None or claim(i))

    out: list[SweepPoint] = []
    failures: list[str] = []
    sols: list[Any] = []
    for i in walk(len(grid), *part, claim=grant):
        p = grid[i]
        t = time.perf_counter()
        try:
            r = points.reach(p)
            s = r.solution
            q = SweepPoint(index=i, p=list(p), value=assessment.value(s), objective=float(s.objective),
                           status=s.status, reason=s.reason, route=r.route, iterations=int(s.iterations),
                           wall_s=time.perf_counter() - t)
            sols.append(s)
        except LowerLevelFailure as e:
            q = SweepPoint(index=i, p=list(p), value=math.nan, objective=math.nan, status="failed", reason=e.reason,
                           route="failed", iterations=0, wall_s=time.perf_counter() - t)
            failures.append(f"p = {list(p)}: {e.reason}")
        out.append(q)
        if on_point:
            on_point(q)
        if progress:
            where = (f"sweep point {len(out)}/{len(grid)}" if part[1] == 1
                     else f"grid point {i + 1}/{len(grid)} ({len(out)} in this part)")
            event: ProgressEvent = {
                "stage": "sweep", "point": len(out), "index": i, "points": len(grid), "p": list(p),
                "value": q["value"], "message": f"{where}: {assessment.name} = {q['value']:.5g}",
            }
            if (p_deg := points.p_deg(p)) is not None:
                event["p_deg"] = p_deg
            progress(event)
    if stopped:  # a point was left because of the cancel (one that finished all of them is not cancelled)
        return SweepResult("cancelled", "cancelled", assessment.describe(), per_axis, out, sols,
                           time.perf_counter() - t0)
    status = "success" if not failures else "failed"
    reason = "" if not failures else f"{len(failures)} of {len(out)} points failed; first: {failures[0]}"
    return SweepResult(status, reason, assessment.describe(), per_axis, out, sols, time.perf_counter() - t0)
