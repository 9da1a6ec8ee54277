"""The lower level of the bilevel problem (6.14): g(p) for any p, by continuation from what is known.

Every p solved so far is kept. A new p is warm-started from the nearest of them (as a homotopy
step starts, ``continuation.step_start``); when that is farther than ``max_step`` —
or the warm solve fails — it is approached by homotopy from the nearest (Section 6.4, "Large
steps in p"), so the solver follows the patient's branch g(p) (Assumption 6.4) instead of jumping
to another local solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..homotopy.continuation import ParametricOCP, Progress, homotopy, step_start
from ..model.parameters import describe, to_units
from ..summaries import ProgressEvent

SAME_P = 1e-12
"""Points closer than this are the same p (the homotopy's last step lands on p_nom up to rounding)."""


class LowerLevelFailure(RuntimeError):
    """g(p) could not be reached: warm start and homotopy from the nearest solutions failed."""

    def __init__(self, p: tuple[float, ...], reason: str) -> None:
        super().__init__(reason)
        self.p = p
        self.reason = reason


@dataclass
class Reached:
    """One upper-level evaluation's lower-level answer and how it was obtained."""

    solution: Any
    route: str
    """'memory' (p was solved before), 'warm' (from the nearest), 'homotopy' (stepped there)."""
    homotopy_solves: int
    attempts: list[str]
    """The reasons of the attempts that failed on the way (empty when the first one worked)."""


class SolvedPoints:
    """g(p) at every p reached so far (their solutions are the warm starts of the next)."""

    def __init__(self, ocp: ParametricOCP, known: list[Any], max_step: float | None,
                 progress: Progress | None = None, max_halvings: int = 3, answers: list[Any] | None = None) -> None:
        """``max_step``: the largest distance (in homotopy steps of each parameter, ``p_step``)
        taken by one warm start; None: any. ``answers``: gaits that answer their own p but start
        no other (g(p_pre) for an analysis continued from g(p_nom), Section 6.4.2)."""
        if not known or not all(s.success for s in known):
            raise ValueError("known: continuation needs at least one converged solution")
        self.ocp = ocp
        self.solutions: list[Any] = list(known)
        self.answers: list[Any] = [s for s in answers or [] if s.success]
        self.max_step = max_step
        self.progress = progress
        self.max_halvings = max_halvings
        self.unreached: list[tuple[float, ...]] = []
        """Every p whose lower level could not be solved (``reach`` raised): attempted solves that
        made no evaluation."""
        self.unreached_homotopy_solves = 0
        """The homotopy steps taken on the way to those p."""
        self.scale = np.asarray(getattr(ocp, "p_step", None) or np.ones(len(known[0].p)), dtype=float)

    def before(self, n: int) -> SolvedPoints:
        """A new store of the first ``n`` solutions only (what was known at some earlier moment):
        its reaches do not warm-start from anything solved since."""
        return SolvedPoints(self.ocp, self.solutions[:n], self.max_step, self.progress, self.max_halvings,
                            self.answers)

    def absorb(self, other: SolvedPoints, n: int) -> None:
        """Take what ``other`` (made by ``before(n)``) solved or failed to since, placed before what
        this store solved after its first ``n``: where both hold a gait at one p, later lookups
        (memory, the nearest warm start) take ``other``'s."""
        self.solutions[n:n] = other.solutions[n:]
        self.unreached += other.unreached
        self.unreached_homotopy_solves += other.unreached_homotopy_solves

    def p_deg(self, p: tuple[float, ...] | list[float]) -> list[float] | None:
        """p in each parameter's unit (degrees for angles), for a progress event, where the OCP
        names its parameters (the gait OCP; not the rocket car)."""
        names = getattr(getattr(self.ocp, "model", None), "parameters", None)
        return to_units(names, p) if names else None

    def describe(self, p: tuple[float, ...] | list[float] | np.ndarray) -> str:
        """p in words, in each parameter's unit ('knee_left_lower = 5°, …'), where the OCP names
        its parameters; else 'p = [solver values]'."""
        names = getattr(getattr(self.ocp, "model", None), "parameters", None)
        values = [float(v) for v in p]
        return describe(names, values) if names else f"p = {values}"

    @staticmethod
    def chebyshev(a: tuple[float, ...] | list[float], b: tuple[float, ...] | list[float]) -> float:
        """Largest change of any component, in the solver's units."""
        return float(np.max(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))))

    def distance(self, a: tuple[float, ...] | list[float], b: tuple[float, ...] | list[float]) -> float:
        """Largest change of any component in its homotopy step (``ocp.p_step``): what decides
        whether a warm start is safe, whatever the parameters' units."""
        return float(np.max(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)) / self.scale))

    def by_distance(self, p: tuple[float, ...]) -> list[Any]:
        """Nearest first; ties in the largest change go to the smaller Euclidean one, so on a grid
        the neighbour along one axis is preferred to the diagonal one (it warm-starts better: on
        the 9×9 sweep a diagonal start once failed after 500 iterations where the axis one took 31)."""
        def key(s: Any) -> tuple[float, float]:
            d = (np.asarray(s.p, dtype=float) - np.asarray(p, dtype=float)) / self.scale
            return float(np.max(np.abs(d))), float(np.linalg.norm(d))
        return sorted(self.solutions, key=key)

    def reach(self, p: tuple[float, ...]) -> Reached:
        """g(p): warm from the nearest solution if close, else (or on failure) by homotopy from
        the nearest, then from the next nearest; LowerLevelFailure if all of that fails."""
        self.ocp.check_p(p)
        answer = next((s for s in self.answers if self.chebyshev(s.p, p) <= SAME_P), None)
        if answer is not None:
            return Reached(answer, "memory", 0, [])
        order = self.by_distance(p)
        nearest = order[0]
        d = self.distance(nearest.p, p)
        if self.chebyshev(nearest.p, p) <= SAME_P:
            return Reached(nearest, "memory", 0, [])
        attempts: list[str] = []
        homotopy_solves = 0
        if self.max_step is None or d <= self.max_step:
            guess = self._predicted(nearest, p)
            sol = self.ocp.solve(p, guess)
            if not sol.success and guess is not nearest:
                first = sol
                sol = self.ocp.solve(p, nearest)
                sol.iterations += first.iterations
                sol.wall_s += first.wall_s
            if sol.success:
                self.solutions.append(sol)
                return Reached(sol, "warm", 0, attempts)
            attempts.append(f"warm start from the nearest solution: {sol.reason}")
        for start in order[:2]:
            dist = self.distance(start.p, p)
            step = self.max_step if self.max_step else dist / 2
            n = max(2, math.ceil(dist / step - 1e-9))
            h = homotopy(self.ocp, start, p, n, progress=self._forward, max_halvings=self.max_halvings)
            homotopy_solves += max(0, len(h.steps) - 1)
            # Every gait the path converged to, the last one too where it failed beyond it.
            self.solutions += h.solutions
            if h.status == "success":
                return Reached(h.final, "homotopy", homotopy_solves, attempts)
            attempts.append(f"homotopy in {n} steps: {h.reason}")
        self.unreached.append(tuple(p))
        self.unreached_homotopy_solves += homotopy_solves
        raise LowerLevelFailure(p, "; ".join(attempts))

    def _predicted(self, nearest: Any, p: tuple[float, ...]) -> Any:
        """The warm start at p from ``nearest``: a homotopy's first step (``step_start``; the tangent
        keeps the corrector on nearest's branch where a plain warm start may settle on another)."""
        return step_start(self.ocp, nearest, p)

    def _forward(self, event: ProgressEvent) -> None:
        if self.progress:
            self.progress({**event, "stage": "approach", "message": "approaching p by " + event["message"]})
