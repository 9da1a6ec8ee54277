"""The upper level of the Training Approach (6.14), (7.33) over a box (Section 6.4).

max_{p ∈ Ω_p} φ(g(p)) — or min, for the best treatment — with NLopt's LN_BOBYQA [124] or the
gradient method of gradient.py, each evaluation solving the lower-level OCP through
``SolvedPoints`` (warm start from the nearest p, homotopy for large steps). Both are local;
``search`` runs them from several points and says whether the answers agree.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import nlopt
import numpy as np

from ..homotopy.continuation import Progress
from ..summaries import AssessmentSummary, Evaluation, ProgressEvent, SearchSummary, Start, UpperLevel
from .assessment import Assessment
from .box import Box
from .solved_points import LowerLevelFailure, SolvedPoints
from .starts import AGREE_TOL, Starts, join_starts, start_points

DEFAULT_REL_TOL = 1e-5
"""Section 7.2.4: BOBYQA's relative tolerance (on p)."""
DEFAULT_ABS_TOL = 1e-7
"""Stops BOBYQA near p = 0, where a relative tolerance alone never does."""
DEFAULT_MAX_EVALS = 60
AT_EVALUATION_LIMIT = "maximum evaluations reached"
"""A start's ``nlopt_result`` when its method stopped at ``max_evals`` before converging (BOBYQA's
or L-BFGS-B's): its answer is the best point so far, not a converged one."""
DEFAULT_INITIAL_STEP = 0.1
"""BOBYQA's first trust radius as a fraction of the box width (1° on Ω_p = [0°, 10°]²): small steps
keep each lower-level solve a warm start near the last (benchmarks/worst_case.py, docs/speed.md)."""


def check_rel_tol(rel_tol: float, field_name: str = "rel_tol") -> float:
    """``rel_tol`` if it is a relative tolerance BOBYQA can stop at (0 < rel_tol < 1); else a
    ValueError naming ``field_name`` (NaN made BOBYQA stop after a few evaluations)."""
    if not (isinstance(rel_tol, (int, float)) and 0 < rel_tol < 1):
        raise ValueError(f"{field_name}: must be a number between 0 and 1, got {rel_tol!r}")
    return float(rel_tol)


def start_result(start: list[float], p_best: list[float], value_best: float, evaluations: int, nlopt_result: str,
                 status: str, reason: str, solution: Any = None, method: UpperLevel = UpperLevel.bobyqa,
                 method_note: str = "") -> Start:
    """One start's answer (``Start``: BOBYQA's or the gradient method's from one start point)."""
    return Start(start=start, p_best=p_best, value_best=value_best, evaluations=evaluations,
                 nlopt_result=nlopt_result, status=status, reason=reason, solution=solution, method=method,
                 method_note=method_note)


@dataclass
class MultiStartResult:
    status: str
    reason: str
    assessment: AssessmentSummary
    maximise: bool
    p_best: list[float]
    value_best: float
    best_solution: Any
    starts: list[Start]
    agree: bool
    evaluations: list[Evaluation]
    homotopy_solves: int
    wall_s: float
    best_start: int = -1
    """Index in ``starts`` of the start whose answer is the result."""
    unreached: int = 0
    """Evaluations whose lower level could not be solved (no ``Evaluation`` records them)."""

    @property
    def method(self) -> UpperLevel:
        """The upper level that found the answer: the best start's (each start's is in ``starts``)."""
        i = self.best_start
        return self.starts[i]["method"] if 0 <= i < len(self.starts) else UpperLevel.bobyqa

    @property
    def lower_level_solves(self) -> int:
        """Upper-level evaluations that needed a lower-level solve (not answered from memory),
        those that failed included."""
        return sum(1 for e in self.evaluations if e["route"] != "memory") + self.unreached

    def summary(self) -> SearchSummary:
        return {
            "status": self.status, "reason": self.reason, "assessment": self.assessment,
            "sense": "max" if self.maximise else "min",
            "p_best": self.p_best, "value_best": self.value_best, "agree": self.agree,
            "starts": [cast(Start, {k: v for k, v in s.items() if k != "solution"}) for s in self.starts],
            "evaluations": list(self.evaluations),
            "lower_level_solves": self.lower_level_solves, "lower_level_failures": self.unreached,
            "upper_level_evaluations": len(self.evaluations),
            "homotopy_solves": self.homotopy_solves, "wall_s": self.wall_s, "method": self.method,
        }


class SearchStopped(Exception):
    """Raised inside the optimiser's callback to end the search (a lower level that cannot be reached)."""


class GradientUnavailable(Exception):
    """An evaluation's gait was solved but its gradient could not be had (gradient.value_gradient):
    the search stops there, as at a point the lower level cannot reach."""


STAGE_WORDS = {"bobyqa": "BOBYQA", "gradient": "gradient"}


class StartEvaluator:
    """One start's upper-level evaluations: g(p) through ``SolvedPoints``, the assessment (and its
    gradient, when asked), recorded as an ``Evaluation``, the best kept, the progress reported.
    Raises ``SearchStopped`` when cancelled or when the lower level cannot be reached (``failure`` says why)."""

    def __init__(self, points: SolvedPoints, assessment: Assessment, maximise: bool, evaluations: list[Evaluation],
                 start_index: int, start: tuple[float, ...], stage: str, progress: Progress | None,
                 cancelled: Callable[[], bool] | None) -> None:
        self.points, self.assessment, self.maximise = points, assessment, maximise
        self.evaluations, self.start_index, self.stage = evaluations, start_index, stage
        self.progress, self.cancelled = progress, cancelled
        self.best: dict[str, Any] = {"p": tuple(start), "v": -math.inf if maximise else math.inf, "sol": None}
        self.failure: list[str] = []

    def __call__(self, p: tuple[float, ...], gradient: Callable[[Any], np.ndarray] | None = None
                 ) -> tuple[float, np.ndarray | None]:
        if self.cancelled and self.cancelled():
            self.failure.append("cancelled")
            raise SearchStopped
        t0 = time.perf_counter()
        try:
            r = self.points.reach(p)
        except LowerLevelFailure as e:
            self.failure.append(f"lower level at {self.points.describe(p)} could not be solved: {e.reason}")
            raise SearchStopped from None
        sol = r.solution
        v = self.assessment.value(sol)
        grad, no_gradient = None, ""
        if gradient is not None and math.isfinite(v):
            try:
                grad = gradient(sol)
            except GradientUnavailable as e:
                no_gradient = str(e)
        self.evaluations.append(Evaluation(
            index=len(self.evaluations) + 1, start=self.start_index, p=list(p), value=v,
            objective=float(sol.objective), status=sol.status, reason=sol.reason, route=r.route,
            homotopy_solves=r.homotopy_solves, iterations=int(sol.iterations), wall_s=time.perf_counter() - t0,
            gradient=None if grad is None else grad.tolist(),
        ))
        if not math.isfinite(v):
            # The gait is recorded, but no optimiser can compare a NaN.
            self.failure.append(f"{self.assessment.name} at {self.points.describe(p)} is not a number ({v})")
            raise SearchStopped
        best = self.best
        if (v > best["v"]) if self.maximise else (v < best["v"]):
            best.update(p=p, v=v, sol=sol)
        if self.progress:
            n = len(self.evaluations)
            event: ProgressEvent = {
                "stage": self.stage, "evaluation": n, "start": self.start_index + 1, "p": list(p), "value": v,
                "best": best["v"], "message": f"{STAGE_WORDS[self.stage]} evaluation {n}: {self.assessment.name} = "
                f"{v:.5g} (best {best['v']:.5g})",
            }
            if (p_deg := self.points.p_deg(p)) is not None:
                event["p_deg"] = p_deg
            self.progress(event)
        if no_gradient:
            self.failure.append(f"the sensitivities at {self.points.describe(p)} could not be computed: "
                                f"{no_gradient}")
            raise SearchStopped
        return v, grad


NLOPT_RESULTS = {1: "converged", 2: "stopval reached", 3: "ftol reached", 4: "xtol reached", 5: AT_EVALUATION_LIMIT,
                 6: "maxtime reached"}
"""NLopt's positive result codes in words (NLOPT_SUCCESS is 1: converged by a test of its own)."""


def bobyqa(
    points: SolvedPoints,
    assessment: Assessment,
    box: Box,
    start: tuple[float, ...],
    maximise: bool,
    evaluations: list[Evaluation],
    start_index: int = 0,
    rel_tol: float = DEFAULT_REL_TOL,
    max_evals: int = DEFAULT_MAX_EVALS,
    initial_step: float = DEFAULT_INITIAL_STEP,
    progress: Progress | None = None,
    cancelled: Callable[[], bool] | None = None,
) -> Start:
    """One BOBYQA run from ``start``; components of zero width stay fixed."""
    free = [i for i, w in enumerate(box.width) if w > 0]
    ev = StartEvaluator(points, assessment, maximise, evaluations, start_index, start, "bobyqa", progress, cancelled)
    best, failure = ev.best, ev.failure

    def full(z: np.ndarray) -> tuple[float, ...]:
        p = list(start)
        for k, i in enumerate(free):
            p[i] = float(z[k])
        return box.clip(p)

    def evaluate(p: tuple[float, ...]) -> float:
        return ev(p)[0]

    n_before = len(evaluations)
    if not free:
        try:
            evaluate(tuple(start))
        except SearchStopped:
            pass
        return start_result(list(start), list(best["p"]), best["v"], len(evaluations) - n_before, "fixed point",
                            "failed" if failure else "success", failure[0] if failure else "", best["sol"])
    opt = nlopt.opt(nlopt.LN_BOBYQA, len(free))
    opt.set_lower_bounds([box.lower[i] for i in free])
    opt.set_upper_bounds([box.upper[i] for i in free])
    obj = (lambda z, g: evaluate(full(z)))
    (opt.set_max_objective if maximise else opt.set_min_objective)(obj)
    opt.set_xtol_rel(rel_tol)
    opt.set_xtol_abs(DEFAULT_ABS_TOL)
    opt.set_maxeval(max_evals)
    opt.set_initial_step([initial_step * box.width[i] for i in free])
    try:
        opt.optimize([start[i] for i in free])
        code = NLOPT_RESULTS.get(opt.last_optimize_result(), f"nlopt result {opt.last_optimize_result()}")
    except SearchStopped:
        code = "stopped"
    except nlopt.RoundoffLimited:
        code = "roundoff limited (the best point is kept)"
    n = len(evaluations) - n_before
    if failure:
        return start_result(list(start), list(best["p"]), best["v"], n, code, "failed", failure[0], best["sol"])
    return start_result(list(start), list(best["p"]), best["v"], n, code, "success", "", best["sol"])


def _one_start(points: SolvedPoints, assessment: Assessment, box: Box, start: tuple[float, ...], maximise: bool,
               evaluations: list[Evaluation], k: int, rel_tol: float, max_evals: int, initial_step: float,
               progress: Progress | None, cancelled: Callable[[], bool] | None, method: str) -> Start:
    from ..ocp.sensitivity import supports
    from .gradient import Method, gradient_search, noise

    m = Method(method)
    if m == Method.bobyqa or (m == Method.auto and not supports(points.ocp)):
        return bobyqa(points, assessment, box, start, maximise, evaluations, k, rel_tol, max_evals, initial_step,
                      progress, cancelled)
    if not supports(points.ocp):
        raise ValueError("method: this lower level has no exact sensitivities; use 'bobyqa' or 'auto'")
    known = len(points.solutions)
    ev = StartEvaluator(points, assessment, maximise, evaluations, k, start, "gradient", progress, cancelled)
    run, ok, why = gradient_search(ev, box, start, max_evals, rel_tol, stop_at_doubt=m != Method.gradient)
    run["method"] = UpperLevel.gradient
    if run["status"] != "success":
        # A step L-BFGS-B took (its first crosses the box) that the lower level cannot reach:
        # 'auto' runs BOBYQA, whose steps are a tenth of the box. Not when the start
        # itself has no gait (nothing was solved): BOBYQA would begin there too.
        if m == Method.gradient or run["reason"] == "cancelled" or run["solution"] is None:
            return run
        why = f"the gradient search stopped: {run['reason']}"
    elif ok:
        return run
    elif m == Method.gradient:
        run["method_note"] = why
        return run
    # BOBYQA as it would run alone: from the start, on what was known before the gradient search.
    # Where the values disagreed with the gradients the gradient's long steps may have reached
    # another branch of local gaits, and warm starts from those would keep BOBYQA on it.
    alone = points.before(known)
    try:
        then = bobyqa(alone, assessment, box, start, maximise, evaluations, k, rel_tol, max_evals, initial_step,
                      progress, cancelled)
    finally:
        points.absorb(alone, known)
    # BOBYQA's answer, not the better of the two: the gradient's was doubted, and where the lower
    # level has several gaits at one p (a 47 kg child at (15°, 3°): φ 0.32779 by the gradient's
    # path, 0.32733 by BOBYQA's), keeping the higher one made 'auto' differ from BOBYQA alone.
    beyond = ((run["value_best"] - then["value_best"]) * (1 if maximise else -1)
              > noise(then["value_best"]))
    if beyond:
        cause = (f"BOBYQA stopped at its evaluation limit ({max_evals}) before converging, so which is "
                 "nearer the answer is not settled (more evaluations or starts would tell)"
                 if then["nlopt_result"] == AT_EVALUATION_LIMIT else
                 "the gradient's long steps may have reached another of the gait's local forms")
        why += (f"; the gradient's path had reached {assessment.name} = {run['value_best']:.6g} at "
                f"{points.describe(run['p_best'])}, beyond BOBYQA's {then['value_best']:.6g}: {cause}")
    return start_result(list(start), then["p_best"], then["value_best"], run["evaluations"] + then["evaluations"],
                        then["nlopt_result"], then["status"], then["reason"], then["solution"],
                        UpperLevel.gradient_then_bobyqa, why)


def search(
    points: SolvedPoints,
    assessment: Assessment,
    box: Box,
    nominal: tuple[float, ...],
    maximise: bool = True,
    starts: Starts = 1,
    rel_tol: float = DEFAULT_REL_TOL,
    max_evals: int = DEFAULT_MAX_EVALS,
    initial_step: float = DEFAULT_INITIAL_STEP,
    progress: Progress | None = None,
    cancelled: Callable[[], bool] | None = None,
    agree_tol: float = AGREE_TOL,
    method: str = "auto",
) -> MultiStartResult:
    """The upper level from each start point (p_nom first), sharing what is solved; ``agree``
    when every start ends within ``agree_tol`` (relative) of the best value. ``method``
    (gradient.Method): 'bobyqa'; 'gradient' (L-BFGS-B with exact gradients); 'auto', the gradient
    where the lower level has sensitivities, BOBYQA instead where they disagree with the values."""
    t0 = time.perf_counter()
    if not box.contains(nominal):
        raise ValueError(f"nominal: p_nom = {list(nominal)} lies outside the box")
    evaluations: list[Evaluation] = []
    runs: list[Start] = []
    unreached_before, unreached_steps_before = len(points.unreached), points.unreached_homotopy_solves
    for k, s in enumerate(start_points(box, nominal, starts)):
        run = _one_start(points, assessment, box, s, maximise, evaluations, k, rel_tol, max_evals, initial_step,
                         progress, cancelled, method)
        runs.append(run)
        if run["status"] != "success":
            break
    i, agree = join_starts([r["value_best"] for r in runs], [r["status"] == "success" for r in runs], maximise,
                           agree_tol) if runs else (-1, False)
    best = runs[i] if runs else None
    failed = next((r for r in runs if r["status"] != "success"), None)
    return MultiStartResult(
        status="failed" if failed else "success",
        reason=failed["reason"] if failed else "",
        assessment=assessment.describe(),
        maximise=maximise,
        p_best=best["p_best"] if best else list(nominal),
        value_best=best["value_best"] if best else math.nan,
        best_solution=best["solution"] if best else None,
        starts=runs,
        agree=agree,
        evaluations=evaluations,
        homotopy_solves=sum(e["homotopy_solves"] for e in evaluations)
        + points.unreached_homotopy_solves - unreached_steps_before,
        wall_s=time.perf_counter() - t0,
        best_start=i,
        unreached=len(points.unreached) - unreached_before,
    )
