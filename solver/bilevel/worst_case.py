"""The clinical questions of Section 4.2 for a gait: worst outcome (7.33) and best treatment.

Worst case (Training Approach, (6.5), (6.14), (7.33)): g(p_pre), homotopy p_pre → p_nom, then
the upper level (BOBYQA or the gradient method, training.py) from p_nom maximising how much
worse φ(g(p)) is, p ∈ Ω_p. The operation is recommended
when even that worst outcome beats the pre-operative gait. Best treatment: the same machinery
minimising over the admissible interventions I_p.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..clinical.assess import measure_values, speed_group
from ..homotopy.continuation import Progress
from ..homotopy.patient_gait import Prediction, gait_at, solve_preop
from ..model.parameters import BY_NAME, describe, per_unit, to_units
from ..model.patient import PatientModel, check_p
from ..ocp.gait_ocp import GaitOCP
from ..ocp.physics_checks import NEWEST_CHECK
from ..ocp.sensitivity import SENSITIVITY_ERRORS, summarise, supports
from ..ocp.solution import GaitSolution
from ..summaries import (
    AnalysisEvaluation,
    AnalysisSensitivity,
    AnalysisStart,
    AnalysisSummary,
    AssessmentSummary,
    SearchSummary,
)
from .assessment import ASSESSMENT_NAMES, Assessment, assessment_for
from .box import Box
from .jumps import jump_near_answer
from .solved_points import SAME_P, SolvedPoints
from .starts import Starts, n_starts
from .sweep import SweepResult, sweep
from .training import (
    DEFAULT_INITIAL_STEP,
    DEFAULT_MAX_EVALS,
    DEFAULT_REL_TOL,
    MultiStartResult,
    check_rel_tol,
    search,
)

log = logging.getLogger(__name__)


def check_box(model: PatientModel, box: Box, field_name: str = "box_deg") -> None:
    """Ω_p must have one interval per parameter and lie in each joint's physical range."""
    if box.dim != len(model.parameters):
        raise ValueError(
            f"{field_name}: expected {len(model.parameters)} intervals "
            f"({', '.join(model.parameters)}), got {box.dim}"
        )
    for corner in box.corners():
        check_p(model, corner, field_name)


def validate_analysis(
    model: PatientModel, box: Box, kind: str, nominal: tuple[float, ...] | None, assessment: str,
    box_field: str = "box_deg", nominal_field: str = "nominal_deg",
) -> tuple[Assessment, tuple[float, ...]]:
    """ValueError naming the field (``box_field``, ``nominal_field``, ``assessment``) for a bad
    kind, box, p_nom or assessment; else (φ, start)."""
    if kind not in ("worst_case", "best_treatment"):
        raise ValueError(f"kind: expected 'worst_case' or 'best_treatment', got {kind!r}")
    a = assessment_for(model, assessment)
    check_box(model, box, box_field)
    corners = f"[{describe(model.parameters, box.lower)}] to [{describe(model.parameters, box.upper)}]"
    if kind == "worst_case":
        if nominal is None:
            raise ValueError(f"{nominal_field}: the worst case needs the planned p_nom")
        check_p(model, nominal, nominal_field)
        if not box.contains(nominal):
            raise ValueError(f"{nominal_field}: p_nom = {describe(model.parameters, nominal)} lies outside the box "
                             f"{corners}")
        return a, tuple(nominal)
    start = box.centre() if nominal is None else tuple(nominal)
    if not box.contains(start):
        raise ValueError(f"{nominal_field}: the start {describe(model.parameters, start)} lies outside the box "
                         f"{corners}")
    return a, start




def best_treatment_start(box: Box, plan: tuple[float, ...] | None) -> tuple[float, ...]:
    """A best treatment's start: the plan where it lies in I_p = ``box`` (so that the answer is
    compared with the plan's own gait, and its homotopy is the prediction's), else the box's centre."""
    return tuple(plan) if plan is not None and box.contains(plan) else box.centre()


@dataclass
class GaitAnalysis:
    """Answer of a worst-case or best-treatment analysis; every ``*_deg`` value is in its
    parameter's unit (degrees for angles; ``parameters`` names them)."""

    kind: str
    status: str
    reason: str
    assessment: AssessmentSummary
    parameters: list[str]
    box_deg: list[list[float]]
    p_preop_deg: list[float]
    p_nominal_deg: list[float] | None
    p_result_deg: list[float] | None
    phi_result: float
    phi_preop: float
    phi_nominal: float
    verdict: str
    margin: float
    search: MultiStartResult | None
    homotopy_solves: int
    wall_s: float
    preop: GaitSolution | None = field(repr=False, default=None)
    nominal: GaitSolution | None = field(repr=False, default=None)
    result: GaitSolution | None = field(repr=False, default=None)
    solutions: list[GaitSolution] = field(repr=False, default_factory=list)
    """Every converged lower-level solution (the cache stores these)."""
    jump_near_answer: str = ""
    """jumps.jump_near_answer: '' unless φ jumps beside the answer."""

    def summary(self) -> AnalysisSummary:
        s: SearchSummary | None = self.search.summary() if self.search else None
        u = functools.partial(to_units, self.parameters)
        evaluations: list[AnalysisEvaluation] = [{
            "index": e["index"], "start": e["start"], "p_deg": u(e["p"]), "value": e["value"],
            "objective": e["objective"], "status": e["status"], "reason": e["reason"], "route": e["route"],
            "homotopy_solves": e["homotopy_solves"], "iterations": e["iterations"], "wall_s": e["wall_s"],
            "gradient_per_unit": None if e["gradient"] is None else per_unit(self.parameters, e["gradient"]),
        } for e in (s["evaluations"] if s else [])]
        starts: list[AnalysisStart] = [{
            "start_deg": u(r["start"]), "p_best_deg": u(r["p_best"]), "value_best": r["value_best"],
            "evaluations": r["evaluations"], "nlopt_result": r["nlopt_result"], "status": r["status"],
            "reason": r["reason"], "method": r["method"], "method_note": r["method_note"],
        } for r in (s["starts"] if s else [])]
        out: AnalysisSummary = {
            "analysis": self.kind, "status": self.status, "reason": self.reason,
            "assessment": self.assessment, "parameters": self.parameters,
            "units": [BY_NAME[n].unit for n in self.parameters], "box_deg": self.box_deg,
            "p_preop_deg": self.p_preop_deg, "p_nominal_deg": self.p_nominal_deg,
            "phi_preop": self.phi_preop, "phi_nominal": self.phi_nominal,
            "verdict": self.verdict, "margin": self.margin,
            "starts_agree": s["agree"] if s else None, "starts": starts, "method": s["method"] if s else None,
            "lower_level_solves": s["lower_level_solves"] if s else 0,
            "lower_level_failures": s["lower_level_failures"] if s else 0,
            "upper_level_evaluations": s["upper_level_evaluations"] if s else 0,
            "approach_solves": s["homotopy_solves"] if s else 0,
            "homotopy_solves": self.homotopy_solves,
            "evaluations": evaluations,
            "wall_s": self.wall_s,
            "jump_near_answer": self.jump_near_answer,
        }
        answer = self.result.summary() if self.result else None
        if self.kind == "worst_case":
            out |= {"p_worst_deg": self.p_result_deg, "phi_worst": self.phi_result, "worst_solution": answer}
        else:
            out |= {"p_best_deg": self.p_result_deg, "phi_best": self.phi_result, "best_solution": answer}
        return out


def _verdict(higher_is_worse: bool, phi_worst: float, phi_preop: float) -> tuple[str, float]:
    """Recommended iff the worst outcome still beats today's gait; margin > 0 by how much."""
    if not (math.isfinite(phi_worst) and math.isfinite(phi_preop)):
        return "undetermined", math.nan
    margin = (phi_preop - phi_worst) if higher_is_worse else (phi_worst - phi_preop)
    return ("recommended" if margin > 0 else "not recommended"), margin


def analyse(
    ocp: GaitOCP,
    box: Box,
    kind: str = "worst_case",
    nominal: tuple[float, ...] | None = None,
    assessment: str = "objective",
    starts: Starts = 1,
    preop: GaitSolution | None = None,
    rel_tol: float = DEFAULT_REL_TOL,
    max_evals: int = DEFAULT_MAX_EVALS,
    initial_step: float = DEFAULT_INITIAL_STEP,
    progress: Progress | None = None,
    cancelled: Any = None,
    known: list[GaitSolution] | None = None,
    method: str = "auto",
) -> GaitAnalysis:
    """Worst case over Ω_p = ``box`` around the plan ``nominal`` (rad), or the best treatment
    over I_p = ``box`` (``kind='best_treatment'``, started from ``nominal``: ``best_treatment_start``). ``known``:
    stored solutions of this OCP's family (g(p) from earlier analyses), used as warm starts and
    answers where p coincides. ``method``: the upper level (gradient.Method)."""
    t0 = time.perf_counter()
    a, nominal = validate_analysis(ocp.model, box, kind, nominal, assessment)
    check_rel_tol(rel_tol)
    n_starts(box.dim, starts)
    p_pre = ocp.model.p()
    names = ocp.model.parameters
    u = functools.partial(to_units, names)

    def failed(reason: str, **kw: Any) -> GaitAnalysis:
        return GaitAnalysis(
            kind=kind, status="failed", reason=reason, assessment=a.describe(), parameters=list(names),
            box_deg=box_units(names, box), p_preop_deg=u(p_pre), p_nominal_deg=u(nominal), p_result_deg=None,
            phi_result=math.nan,
            phi_preop=kw.get("phi_preop", math.nan), phi_nominal=kw.get("phi_nominal", math.nan),
            verdict="undetermined", margin=math.nan, search=kw.get("search"),
            homotopy_solves=kw.get("homotopy_solves", 0), wall_s=time.perf_counter() - t0,
            preop=kw.get("preop"), nominal=kw.get("nominal"), solutions=kw.get("solutions", []),
        )

    stored = usable(ocp, known)
    preop = preop_gait(ocp, preop, stored, progress)
    if not preop.success:
        return failed(f"pre-operative solve failed: {preop.reason}", preop=preop)
    phi_preop = a.value(preop)
    pred = reach_nominal(ocp, nominal, preop, stored, progress)
    h_solves = pred.homotopy.solves if pred.homotopy else 0
    path = [preop, *(pred.homotopy.solutions if pred.homotopy else [])]
    if pred.status != "success":
        return failed(f"homotopy to p_nom failed: {pred.reason}", phi_preop=phi_preop, preop=preop,
                      homotopy_solves=h_solves, solutions=[s for s in path if s.success])
    phi_nom = a.value(pred.nominal)
    # The upper level continues g(p) from g(p_nom) (6.14), not from the gaits of the approach
    # from p_pre: where the lower level has two branches, both methods then follow the same one
    # (a 57.7 kg child: φ 0.3396 at (10°, 10°) from the approach's (8.57°, 5.71°), 0.3403 by every
    # homotopy from g(p_nom), which BOBYQA's iterates follow). g(p_pre) answers p_pre itself and
    # starts nothing else: a box holding p_pre nearer a step's end than p_nom led the gradient's
    # first step onto the pre-operative branch (an 11-year-old's peak knee torque, 22.98 there
    # against 24.61 on g(p_nom)'s at the same corner, without a note).
    # Stored gaits of this plan's approach (a fanned-out job's parent kept them, as did an earlier
    # job of the plan) are left out as this run's are: each part, and each later job, then seeds
    # what one process seeds.
    at_pre = {id(s) for s in [preop, *stored] if SolvedPoints.chebyshev(s.p, preop.p) <= SAME_P} - {id(pred.nominal)}
    approach = {id(s) for s in stored if _on_approach(s.p, preop.p, nominal)}
    points = SolvedPoints(ocp, [s for s in [pred.nominal, *stored] if box.contains(s.p) and id(s) not in at_pre
                                and id(s) not in approach],
                          max_step=1.0, progress=progress,
                          answers=[s for s in [preop, *stored] if id(s) in at_pre and box.contains(s.p)])
    maximise = a.higher_is_worse if kind == "worst_case" else not a.higher_is_worse
    res = search(points, a, box, tuple(nominal), maximise, starts, rel_tol, max_evals, initial_step,
                 progress, cancelled, method=method)
    seeded = {id(s) for s in points.solutions}
    sols = [s for s in path if s.success and id(s) not in seeded] + [s for s in points.solutions if s.success]
    if res.status != "success":
        return failed(res.reason, phi_preop=phi_preop, phi_nominal=phi_nom, search=res, preop=preop,
                      nominal=pred.nominal, homotopy_solves=h_solves, solutions=sols)
    if kind == "worst_case":
        verdict, margin = _verdict(a.higher_is_worse, res.value_best, phi_preop)
    else:
        verdict, margin = "best treatment", (
            (phi_preop - res.value_best) if a.higher_is_worse else (res.value_best - phi_preop))
    return GaitAnalysis(
        kind=kind, status="success", reason="", assessment=a.describe(), parameters=list(names),
        box_deg=box_units(names, box), p_preop_deg=u(p_pre), p_nominal_deg=u(nominal), p_result_deg=u(res.p_best),
        phi_result=res.value_best, phi_preop=phi_preop, phi_nominal=phi_nom, verdict=verdict, margin=margin,
        search=res, homotopy_solves=h_solves, wall_s=time.perf_counter() - t0,
        preop=preop, nominal=pred.nominal, result=res.best_solution, solutions=sols,
        jump_near_answer=jump_near_answer(res.evaluations, res.p_best, res.value_best, box, points.describe),
    )


def _on_approach(p: list[float] | tuple[float, ...], p_pre: list[float] | tuple[float, ...],
                 p_nom: tuple[float, ...]) -> bool:
    """Whether p lies strictly between p_pre and p_nom on the straight approach of Section 6.4.2."""
    a, b, x = (np.asarray(v, dtype=float) for v in (p_pre, p_nom, p))
    d = b - a
    if not np.any(d):
        return False
    t = float((x - a) @ d / (d @ d))
    return 1e-9 < t < 1 - 1e-9 and float(np.max(np.abs(a + t * d - x))) <= 1e-9 * max(1.0, float(np.max(np.abs(d))))


def analysis_sensitivity(ocp: GaitOCP, res: GaitAnalysis) -> AnalysisSensitivity:
    """``sensitivity``: role → sensitivity.summarise at the plan ('nominal') and at the answer
    ('worst' or 'best'): dφ/dp of the analysis's assessment, of every assessment and of every
    clinical measure (against the speed group of today's gait), per unit of each parameter; 'nominal' is
    the search's start (a best treatment's: ``best_treatment_start``). Empty when the
    analysis failed or the lower level has no sensitivities. ``sensitivity_errors``: role → why,
    where one could not be computed (the answer is kept)."""
    if res.status != "success" or res.preop is None or not supports(ocp):
        return {"sensitivity": {}}
    measures = measure_values(ocp.model, speed_group(res.preop, ocp.model))
    every = [assessment_for(ocp.model, n) for n in ASSESSMENT_NAMES if n != "objective"]

    def values(sol: GaitSolution) -> dict[str, float]:
        v = measures(sol)
        return v | {e.name: e.value(sol) for e in every if e.name not in v}

    a = assessment_for(ocp.model, res.assessment["name"])
    phi = None if a.name == "objective" else a.value
    key = "worst" if res.kind == "worst_case" else "best"
    out: AnalysisSensitivity = {"sensitivity": {}}
    for role, sol in (("nominal", res.nominal), (key, res.result)):
        if sol is None or not sol.success:
            continue
        try:
            out["sensitivity"][role] = summarise(ocp, sol, values, phi)
        except SENSITIVITY_ERRORS as e:
            log.warning("sensitivities at the %s could not be computed", role, exc_info=True)
            out.setdefault("sensitivity_errors", {})[role] = f"{type(e).__name__}: {e}"[:500]
    return out


def gait_sweep(
    ocp: GaitOCP,
    box: Box,
    per_axis: int = 5,
    nominal: tuple[float, ...] | None = None,
    assessment: str = "objective",
    preop: GaitSolution | None = None,
    progress: Progress | None = None,
    cancelled: Any = None,
    known: list[GaitSolution] | None = None,
) -> SweepResult:
    """φ(g(p)) on a ``per_axis``-point grid of ``box`` (Fig. 7.13): g(p_pre), homotopy to
    ``nominal`` (default the centre), then the grid, each point from its neighbour."""
    t0 = time.perf_counter()
    a, start = validate_analysis(ocp.model, box, "best_treatment", nominal, assessment)
    stored = usable(ocp, known)
    preop = preop_gait(ocp, preop, stored, progress)
    if not preop.success:
        return SweepResult("failed", f"pre-operative solve failed: {preop.reason}", a.describe(), per_axis,
                           [], [], time.perf_counter() - t0)
    pred = reach_nominal(ocp, start, preop, stored, progress)
    h = pred.homotopy.solves if pred.homotopy else 0
    if pred.status != "success":
        return SweepResult("failed", f"homotopy to the start failed: {pred.reason}", a.describe(), per_axis,
                           [], [], time.perf_counter() - t0, a.value(preop), h)
    path = [preop, *(pred.homotopy.solutions if pred.homotopy else []), pred.nominal, *stored]
    res = sweep(SolvedPoints(ocp, path, 1.0, progress), a, box, per_axis, progress,
                cancelled)
    res.phi_preop, res.homotopy_solves = a.value(preop), h
    res.wall_s = time.perf_counter() - t0
    return res


def usable(ocp: GaitOCP, known: list[GaitSolution] | None) -> list[GaitSolution]:
    """The converged stored solutions that belong to this OCP (same family and size) and pass
    today's physical checks: one stored before a check existed (no ``NEWEST_CHECK``) is checked
    again, and dropped if it fails."""
    out = []
    for k in known or []:
        if not (k.success and k.family == ocp.solution_family and len(k.w) == ocp.layout.size):
            continue
        if NEWEST_CHECK not in k.checks:
            k.checks = ocp.physical_checks(k)
            if not k.checks["all_passed"]:
                continue
        out.append(k)
    return out


def at(solutions: list[GaitSolution], p: tuple[float, ...]) -> GaitSolution | None:
    """A solution at exactly p (up to rounding), if there is one."""
    return next((s for s in solutions if SolvedPoints.chebyshev(s.p, p) <= SAME_P), None)


def preop_gait(ocp: GaitOCP, given: GaitSolution | None = None, stored: list[GaitSolution] | None = None,
               progress: Progress | None = None, others: list[GaitSolution] | None = None) -> GaitSolution:
    """g(p_pre), the first of: ``given`` if it converged; a stored solution at p_pre; a solve
    (``solve_preop``), warm from a failed ``given``, else by homotopy in θ from the nearest of
    ``others`` (other patients' solutions) and the reference gaits, else from the kinematic guess."""
    if given is not None and given.success:
        return given
    if (hit := at(stored or [], ocp.model.p())) is not None:
        return hit
    return solve_preop(ocp, given, progress, others)


def reach_nominal(ocp: GaitOCP, p: tuple[float, ...], preop: GaitSolution, stored: list[GaitSolution],
                  progress: Progress | None) -> Prediction:
    """g(p) from a stored solution at p if there is one, else by homotopy from g(p_pre)."""
    hit = at(stored, p)
    if hit is not None:
        return Prediction(preop=preop, nominal=hit, homotopy=None, wall_s=0.0)
    return gait_at(ocp, p, preop=preop, progress=progress)


def box_units(names: tuple[str, ...] | list[str], box: Box) -> list[list[float]]:
    """Ω_p as [lo, hi] per parameter in its unit (degrees for angles)."""
    return [list(v) for v in zip(to_units(names, box.lower), to_units(names, box.upper), strict=True)]
