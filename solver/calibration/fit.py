"""Calibration: the patient parameters θ_fit whose gait g(θ) matches a measured gait (bilevel).

min over θ_fit in the registry's fit ranges of the misfit (``misfit.py``) of g(θ_fit), the
solution of (7.32) — the Training Approach's structure (6.14) with the misfit as the upper
level's objective: BOBYQA on the upper level (``bilevel/training.py``), the lower level reached
by warm starts and homotopy from the solutions known so far (``bilevel/solved_points.py``). The
thesis takes a calibrated OCP as given (Sections 4.2 and 8); this is how gaitplan gets one.
Timings: ``benchmarks/calibration.py``.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..bilevel.assessment import Assessment
from ..bilevel.box import Box
from ..bilevel.solved_points import SolvedPoints
from ..bilevel.training import bobyqa
from ..bilevel.worst_case import preop_gait
from ..homotopy.continuation import Progress
from ..homotopy.patient_gait import Prediction, gait_at, solve_preop
from ..measured.gait import MeasuredGait
from ..model.parameters import BY_NAME, CALIBRATABLE, parameter, to_units
from ..model.patient import PatientModel
from ..ocp.gait_ocp import GaitOCP
from ..ocp.solution import GaitSolution
from ..summaries import CalibrationSummary, Evaluation
from .misfit import POOR_FIT_LARGEST_DEG, POOR_FIT_RMS_DEG, POOR_FIT_STEP_TIME, Misfit, poor_fit_because

MAX_EVALUATIONS = 60
EVALUATIONS_RANGE = (5, 200)
"""What ``max_evals`` may be: fewer than 5 cannot move BOBYQA past its first model of the misfit."""
INITIAL_STEP = 0.05
"""BOBYQA's first trust radius as a fraction of each fit range (3.5° on a knee bound's 70°)."""
REL_TOL = 1e-3
"""BOBYQA's relative tolerance on the fitted values: 0.01° on a 10° bound, 1 mm on a stride."""
BRANCH_CHECKS = 2
"""Times the answer is re-reached by homotopy from the start, and the search resumed if that fits better."""
BOUND_MARGIN_DEG = 10.0
"""A fitted virtual bound keeps this much range of motion against its partner."""


def check_max_evaluations(n: int, field_name: str = "max_evaluations") -> int:
    """``n`` if it lies in ``EVALUATIONS_RANGE``; ValueError naming ``field_name`` otherwise."""
    lo, hi = EVALUATIONS_RANGE
    if not lo <= n <= hi:
        raise ValueError(f"{field_name}: must be between {lo} and {hi}, got {n}")
    return n


def check_fit(model: PatientModel, fit: tuple[str, ...] | list[str], field_name: str = "fit") -> tuple[str, ...]:
    """The fitted parameters' names, checked: calibratable (each with a fit range), distinct, and
    entering the dynamics (a virtual bound of a joint with passive forces)."""
    names = tuple(fit)
    if not names:
        raise ValueError(f"{field_name}: name at least one parameter")
    if len(set(names)) != len(names):
        raise ValueError(f"{field_name}: names must be distinct")
    for n in names:
        parameter(n, field_name, CALIBRATABLE)
    try:
        model.with_parameters(names)
    except ValueError as e:
        raise ValueError(f"{field_name}: {str(e).split(': ', 1)[-1]}") from None
    return names


def fit_box(model: PatientModel) -> Box:
    """Each fitted parameter's registry fit range (solver units), narrowed so that a virtual
    bound keeps ``BOUND_MARGIN_DEG`` against its partner and stays inside the angle bound (7.29)."""
    lo, hi = [], []
    margin = np.radians(BOUND_MARGIN_DEG)
    for n in model.parameters:
        par = BY_NAME[n]
        assert par.fit is not None
        a, b = par.to_internal(par.fit[0]), par.to_internal(par.fit[1])
        if n.endswith("_lower") and n[:-6] + "_upper" in BY_NAME:
            b = min(b, model.value(n[:-6] + "_upper") - margin)
        elif n.endswith("_upper") and n[:-6] + "_lower" in BY_NAME:
            a = max(a, model.value(n[:-6] + "_lower") + margin)
        if par.angle:
            a, b = max(a, -model.gait.angle_bound + margin), min(b, model.gait.angle_bound - margin)
        if not a < b:
            raise ValueError(f"fit: {n} has no room to move between its partner and its fit range")
        lo.append(a)
        hi.append(b)
    return Box(tuple(lo), tuple(hi))


@dataclass
class Calibration:
    """The fitted parameters, how well g(θ) then matches the measured gait, and the cost:
    ``result`` is the JSON form (solver/summaries.py), the rest what only Python callers need."""

    result: CalibrationSummary
    evaluations: list[Evaluation]
    model: PatientModel | None = field(default=None, repr=False)
    """The calibrated patient: the fitted values in, its intervention parameters as before."""
    solution: GaitSolution | None = field(default=None, repr=False)
    solutions: list[GaitSolution] = field(default_factory=list, repr=False)

    @property
    def status(self) -> str:
        return self.result["status"]

    @property
    def reason(self) -> str:
        return self.result["reason"]

    def summary(self) -> CalibrationSummary:
        return self.result


def _around(box: Box, p: tuple[float, ...], steps: tuple[float, ...]) -> list[tuple[float, ...]]:
    """p and its neighbours half a homotopy step away along each axis, inside the box."""
    out = [p]
    for i, h in enumerate(steps):
        for sign in (-1.0, 1.0):
            q = list(p)
            q[i] += sign * h / 2
            out.append(box.clip(q))
    return out


def _named(names: tuple[str, ...], values: tuple[float, ...] | list[float]) -> dict[str, float]:
    return dict(zip(names, to_units(names, list(values)), strict=True))


def calibrate(
    ocp: GaitOCP,
    gait: MeasuredGait,
    patient: PatientModel | None = None,
    preop: GaitSolution | None = None,
    known: list[GaitSolution] | None = None,
    max_evals: int = MAX_EVALUATIONS,
    progress: Progress | None = None,
    cancelled: Callable[[], bool] | None = None,
) -> Calibration:
    """Fit ``ocp.model.parameters`` (``check_fit``) to ``gait``, starting from the model's values.
    ``patient``: the patient as stored (its intervention parameters are restored on the result);
    ``preop``: g at the start, if solved; ``known``: stored solutions of this OCP's family."""
    t0 = time.perf_counter()
    check_max_evaluations(max_evals)
    model = ocp.model
    names = check_fit(model, model.parameters)
    misfit = Misfit.of(gait)
    box = fit_box(model)
    start = box.clip(model.p())
    box_units = {n: to_units((n,), [a]) + to_units((n,), [b]) for n, a, b in zip(names, box.lower, box.upper,
                                                                                   strict=True)}
    base = patient or model
    solved_here = preop is None or not preop.success
    preop = preop_gait(ocp, preop, progress=progress)

    def done(status: str, reason: str, sol: GaitSolution | None, evals: list[Evaluation], solved: int,
             sols: list[GaitSolution]) -> Calibration:
        rms = misfit.rms_deg(sol) if sol is not None else {}
        largest = misfit.max_difference_deg(sol) if sol is not None else {}
        steps = misfit.step_times(sol) if sol is not None else {}
        before = misfit.rms_deg(preop) if preop.success else {}
        worst = max(rms.values()) if rms else float("nan")
        because = poor_fit_because(rms, largest, steps)
        poor = bool(because)
        edge = [n for n, v, lo, hi in zip(names, sol.p, box.lower, box.upper, strict=True)
                if min(v - lo, hi - v) <= 1e-3 * (hi - lo)] if sol is not None else []
        if status != "success":
            msg = f"calibration failed: {reason}"
        else:
            was = f" (before calibration {max(before.values()):.1f}°)" if before else ""
            msg = (f"poor fit: the model cannot reproduce this child's measured gait: {'; '.join(because)} (largest "
                   f"RMS {worst:.2f}°{was}); predictions from this model deserve less trust" if poor else
                   f"good fit: hip and knee flexion of both sides within {worst:.2f}° RMS of the measured gait"
                   f"{was}, within {POOR_FIT_LARGEST_DEG:g}° everywhere and the step times within "
                   f"{100 * POOR_FIT_STEP_TIME:.0f} %; the threshold of a poor fit is {POOR_FIT_RMS_DEG:g}° RMS")
            if edge:
                msg += (f"; {', '.join(BY_NAME[n].words for n in edge)} ended on the edge of its search range "
                        f"({', '.join(edge)}), so the best fit may lie "
                        "beyond it")
        fitted = tuple(sol.p) if sol is not None else start
        calibrated = base.with_values(dict(zip(names, fitted, strict=True))) if sol is not None else None
        r4 = functools.partial(round, ndigits=4)
        result: CalibrationSummary = {
            "status": status, "reason": reason, "fit": list(names), "start": _named(names, start),
            "fitted": _named(names, fitted), "box": box_units,
            "rms_deg": {k: r4(v) for k, v in rms.items()}, "rms_start_deg": {k: r4(v) for k, v in before.items()},
            "max_difference_deg": {k: r4(v) for k, v in largest.items()},
            "at_range_edge": edge, "step_times": steps,
            "misfit": misfit.value(sol) if sol is not None else float("nan"), "poor_fit": poor,
            "poor_fit_because": because,
            "poor_fit_threshold_deg": POOR_FIT_RMS_DEG, "message": msg, "lower_level_solves": solved,
            "upper_level_evaluations": len(evals), "wall_s": time.perf_counter() - t0,
            "calibrated_patient": calibrated.to_dict() if calibrated else None,
        }
        return Calibration(result, evals, calibrated, sol, sols)

    if not preop.success:
        return done("failed", f"the gait at the start could not be solved: {preop.reason}", None, [],
                    int(solved_here), [])
    upper = Assessment("misfit", "deg²", True, "mean squared difference from the measured gait", misfit.value)
    evaluations: list[Evaluation] = []
    seeds, p0, step = [preop, *(known or [])], start, INITIAL_STEP
    best: GaitSolution | None = None
    solved, sols, reason = int(solved_here), [], ""
    for _ in range(BRANCH_CHECKS + 1):
        points = SolvedPoints(ocp, seeds, max_step=1.0, progress=progress)
        n0 = len(evaluations)
        run = bobyqa(points, upper, box, p0, False, evaluations, rel_tol=REL_TOL, max_evals=max_evals,
                     initial_step=step, progress=progress, cancelled=cancelled)
        solved += sum((e["route"] != "memory") + e["homotopy_solves"] for e in evaluations[n0:])
        solved += len(points.unreached) + points.unreached_homotopy_solves
        sols += [s for s in points.solutions if s.success and s not in sols]
        if run["solution"] is not None and (best is None or misfit.value(run["solution"]) < misfit.value(best)):
            best = run["solution"]
        if run["status"] != "success" or best is None:
            reason = run["reason"]
            break
        # The branch check: g at the answer by the prediction's own route, homotopy from the start
        # (Assumption 6.4), and at its neighbours (± half a homotopy step of each parameter) from
        # that route's last step but one. Warm starts from far-off neighbours can land on another
        # local solution of (7.32), on a branch that ends near the answer; if a route's solution
        # fits better, the search goes on from it.
        if progress:
            progress({"stage": "calibration", "message": "checking the fit's branch by homotopy from the start"})
        found = None
        route = gait_at(ocp, tuple(best.p), preop=preop)
        steps = route.homotopy.solutions if route.homotopy else []
        anchor = steps[-2] if len(steps) > 1 and steps[-2].success else preop
        solved += route.homotopy.solves if route.homotopy else 0
        path: Prediction | None = None
        for c in _around(box, tuple(best.p), ocp.p_step):
            reached = route if c == tuple(best.p) else gait_at(ocp, c, preop=anchor)
            if reached is not route:
                solved += reached.homotopy.solves if reached.homotopy else 0
            if reached.status == "success" and misfit.value(reached.nominal) < misfit.value(found or best) * (1 - 1e-3):
                found, path = reached.nominal, reached
        # And the answer by the route a new patient's gait takes (solve_preop: by homotopy in θ from
        # the nearest reference child): the calibrated patient solved afresh reaches that gait, and
        # an independent check found it fitting a truth made so (4.7° RMS) where the route from the
        # start did not.
        afresh = GaitOCP(ocp.model.with_values(dict(zip(names, best.p, strict=True))), ocp.options)
        fresh = solve_preop(afresh)
        solved += afresh.solves
        if fresh.success and misfit.value(fresh) < misfit.value(found or best) * (1 - 1e-3):
            found, path = fresh, None
        if found is None:
            break
        best = found
        sols.append(best)
        seeds = [preop, *(path.homotopy.solutions if path is not None and path.homotopy else []), best]
        p0, step = tuple(best.p), INITIAL_STEP / 4
    return done("failed" if reason else "success", reason, best, evaluations, solved, sols)
