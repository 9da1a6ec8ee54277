"""A gradient-based upper level for the worst case and the best treatment (Chapter 8's outlook):
projected quasi-Newton on the box (L-BFGS-B), each evaluation's gradient exact from the lower
level's solution (ocp/sensitivity.py), and a check that the gradients agree with the values.

Where an active-set change makes φ(g(·)) non-smooth the gradients and the values disagree; the
check compares, between consecutive evaluations, the change of φ with the trapezoidal prediction
½(∇φ_a + ∇φ_b)·(p_b − p_a) (exact for a quadratic); a step that disagrees is halved, with a
solve at its midpoint, so that a smooth φ on a long step is not taken for a kink. ``Method.auto``
then runs BOBYQA as it would alone (from the start, on the gaits known before the gradient
search), and BOBYQA's answer is the start's.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum
from typing import Any

import numpy as np
from scipy.optimize import minimize

from ..ocp.gait_ocp import GaitOCP
from ..ocp.sensitivity import SENSITIVITY_ERRORS, objective_gradient, sensitivity, supports
from ..summaries import Start
from .assessment import Assessment
from .box import Box
from .training import (
    AT_EVALUATION_LIMIT,
    DEFAULT_ABS_TOL,
    DEFAULT_INITIAL_STEP,
    DEFAULT_REL_TOL,
    GradientUnavailable,
    SearchStopped,
    StartEvaluator,
    start_result,
)


class Method(StrEnum):
    """The upper level's method (``--method``, the jobs' ``method`` option)."""

    auto = "auto"
    """Gradient where the lower level has exact sensitivities; BOBYQA, run as it would alone, where
    they disagree with the values or a gradient step reaches no gait; BOBYQA where there are none."""
    gradient = "gradient"
    bobyqa = "bobyqa"


METHOD_HELP = ("the upper level: 'gradient' (projected quasi-Newton with exact sensitivities), 'bobyqa', or 'auto' "
               "(the gradient; where the gradients disagree with the values or a step reaches no gait, BOBYQA as it "
               "would run alone)")
"""``Method`` in words, for ``--method`` and the jobs' ``method`` option."""


CONSISTENCY = 0.25
"""Largest relative mismatch between a step's change of φ and its gradient prediction."""
CONSISTENCY_ABS = 1e-6
"""…plus this much, relative to |φ|: IPOPT's tolerance (``OCPOptions.tol``); two solves at one p
differ by some 1e-7."""
REFINE_DEPTH = 4
"""Halvings of a step whose gradients disagree with its values before it counts as non-smooth
(``smooth_between``). Four: a best treatment of a child's left knee on [−20°, 10°] from −5° took
three, down to a 1.9° step, where φ's curvature halves within 2° (``tests/test_sensitivity.py``)."""
REFINE_BUDGET = 8
"""Midpoint solves the check of one L-BFGS-B run may spend on halving; past them a disagreement
is only unconfirmed."""
HALVES_RATIO = (0.1, 0.5)
"""Where the halves' summed mismatch must lie, as a fraction of the step's: a smooth φ's
trapezoid error goes with the cube of the step, so two halves miss by about a quarter of the whole
(0.18–0.31 on the child's smooth φ above). A kink at the centre of a half hides in it (fraction 0),
one nearer the step's centre than a quarter sends the halves' mismatch against the step's."""
MAX_RESTARTS = 3
"""L-BFGS-B runs again from a smoothness check's midpoint that is better than a run's answer, at
most this often (a child's best treatment: the first run ended on an edge at φ 0.19584, a check
midpoint had 0.19550, the interior optimum is 0.19531)."""
GRADIENT_TOL = 1e-7
"""L-BFGS-B stops when the projected gradient (per solver unit of p, times the box width) is below this."""

Point = tuple[np.ndarray, float, np.ndarray]
"""(p, φ, ∇φ) of one evaluation."""


class NoteKind(StrEnum):
    """What a gradient search's ``method_note`` reports (the report words each kind its own way)."""

    not_smooth = "is not smooth there"
    """The gradients disagreed with the values, and halving the step confirmed it."""
    unconfirmed = "could not be confirmed smooth"
    """They disagreed, and the check could not go on to tell a kink from curvature."""
    stopped = "the gradient search stopped"
    """A step reached no gait, or its sensitivities could not be computed."""
    several_optima = "has several local optima"
    """The check's midpoints kept finding better values than the search's runs reached."""

    @classmethod
    def of(cls, note: str) -> NoteKind | None:
        """The kind a note says, None for no note."""
        return next((k for k in cls if k.value in note), None) if note else None


def value_gradient(ocp: GaitOCP, assessment: Assessment, sol: Any) -> np.ndarray:
    """d assessment(g(p))/dp at a solution: the envelope theorem for the objective, the
    linearised solution for any other assessment. ``GradientUnavailable`` where the numbers
    fail (``SENSITIVITY_ERRORS``) or give a non-finite gradient."""
    try:
        if assessment.name == "objective":
            g = objective_gradient(ocp, sol)
        else:
            g = sensitivity(ocp, sol).of(ocp, sol, assessment.value)
    except SENSITIVITY_ERRORS as e:
        raise GradientUnavailable(f"{type(e).__name__}: {e}"[:300]) from e
    if not np.all(np.isfinite(g)):
        raise GradientUnavailable(f"the gradient is not finite ({np.asarray(g).tolist()})")
    return np.asarray(g, dtype=float)


def mismatch(a: Point, b: Point) -> tuple[float, float, float]:
    """(φ_b − φ_a minus its trapezoidal prediction ½(∇φ_a + ∇φ_b)·(p_b − p_a), the prediction, the change)."""
    (pa, va, ga), (pb, vb, gb) = a, b
    pred, actual = 0.5 * float((ga + gb) @ (pb - pa)), vb - va
    return actual - pred, pred, actual


def noise(value: float) -> float:
    """How far two solves of the lower level at one p may differ in φ (``CONSISTENCY_ABS``)."""
    return CONSISTENCY_ABS * max(abs(value), 1.0)


def _noise(a: Point) -> float:
    return noise(a[1])


Where = Callable[[np.ndarray], str] | None
"""How a note names a p (in the parameters' units); None: 'two evaluations'."""


def _mismatch_words(a: Point, b: Point, where: Where) -> str:
    _, pred, actual = mismatch(a, b)
    between = f"from {where(a[0])} to {where(b[0])}" if where is not None else "between two evaluations"
    return f"the gradient predicts a change of {pred:.4g} {between}, the values change by {actual:.4g}"


FLAT = 30.0
"""A step whose predicted and actual changes of φ are both below this many times the lower level's
noise (``noise``) tells nothing of smoothness: near an interior optimum they are some 1e-6 to 2e-5
of φ (a child's best treatment: −2.0e-5 predicted, −1.3e-5 found, where 10× sent 'auto' on to
BOBYQA at 1.3× its cost), and their ratio is the solves' noise. 30×: 3e-5 of φ, a thirtieth of
the 0.1 % within which the methods must agree."""


def disagreement(a: Point, b: Point, where: Where = None) -> str:
    """'' if φ's change from a to b is its trapezoidal prediction within ``CONSISTENCY`` (and the
    lower level's accuracy), or both are within ``FLAT`` times that accuracy; else the mismatch in words."""
    if not np.any(b[0] - a[0]):
        return ""
    e, pred, actual = mismatch(a, b)
    if max(abs(pred), abs(actual)) <= FLAT * _noise(a):
        return ""
    if abs(e) <= CONSISTENCY * max(abs(pred), abs(actual)) + _noise(a):
        return ""
    return (f"{_mismatch_words(a, b, where)}: φ(g(p)) {NoteKind.not_smooth} (an active-set change, or another "
            "branch of local gaits)")


Midpoint = Callable[[np.ndarray], Point | str]
"""The evaluation at a midpoint (a lower-level solve), or why there is none."""


def smooth_between(a: Point, b: Point, at: Midpoint, depth: int = REFINE_DEPTH, where: Where = None) -> str:
    """'' if φ is smooth from a to b as far as ``depth`` halvings tell, else why not. Where the
    step disagrees, its midpoint is evaluated (``at``) and: the halves' summed mismatch must be
    the fraction ``HALVES_RATIO`` of the step's that a smooth φ gives, and each half that still
    disagrees is halved in turn. Where a midpoint cannot be had, the step is only
    ``NoteKind.unconfirmed``. A kink whose gradient jump is small beside the step's change of φ
    can still pass, as with any finite test."""
    why = disagreement(a, b, where)
    if not why or depth == 0:
        return why
    m = at(0.5 * (a[0] + b[0]))
    if isinstance(m, str):
        return f"{_mismatch_words(a, b, where)}, and φ(g(p)) {NoteKind.unconfirmed}: {m}"
    e = mismatch(a, b)[0]
    halves = mismatch(a, m)[0] + mismatch(m, b)[0]
    lo, hi = HALVES_RATIO
    if abs(e) > 10 * _noise(a) and not lo <= halves / e <= hi:  # else the ratio is the values' noise
        return (f"{why}; its halves miss by {halves:.3g} together, where a smooth φ would miss by about a "
                f"quarter of {e:.3g}")
    return smooth_between(a, m, at, depth - 1, where) or smooth_between(m, b, at, depth - 1, where)


def consistent(trace: list[Point], at: Midpoint | None = None, where: Where = None) -> tuple[bool, str]:
    """Whether consecutive evaluations agree with their gradients (``smooth_between`` each step
    when ``at`` can evaluate midpoints, else the steps alone); else the first disagreement in words."""
    for a, b in zip(trace[:-1], trace[1:], strict=True):
        why = smooth_between(a, b, at, where=where) if at is not None else disagreement(a, b, where)
        if why:
            return False, why
    return True, ""


class _StepBelowTolerance(Exception):
    """L-BFGS-B asked for a point within BOBYQA's tolerance on p of one it has: φ is flat there
    to the lower level's accuracy, and its line search would go on solving near-copies."""


def gradient_search(ev: StartEvaluator, box: Box, start: tuple[float, ...], max_evals: int = 30,
                    rel_tol: float = DEFAULT_REL_TOL, stop_at_doubt: bool = True) -> tuple[Start, bool, str]:
    """L-BFGS-B from ``start`` over the box, evaluating through ``ev`` (stage 'gradient'), until
    its own tests or a step below BOBYQA's tolerance on p (``rel_tol``, ``DEFAULT_ABS_TOL``) stop
    it, and again from a better point the smoothness check found; (result, gradients consistent,
    why not). ``stop_at_doubt``: no run after a check that doubted the gradients (another method
    takes over); else the search goes on from the better point all the same."""
    free = [i for i, w in enumerate(box.width) if w > 0]
    width = np.array([box.width[i] for i in free])
    best, failure, evaluations = ev.best, ev.failure, ev.evaluations
    points, assessment = ev.points, ev.assessment
    ocp = points.ocp
    if not supports(ocp):  # as _one_start checks before: only the gait OCP has sensitivities
        raise ValueError("method: this lower level has no exact sensitivities; use 'bobyqa' or 'auto'")
    sign = -1.0 if ev.maximise else 1.0
    evaluated: dict[tuple[float, ...], Point] = {}
    """Every evaluation with its gradient, by its z."""
    solved: dict[tuple[float, ...], Any] = {}
    """Their gaits."""
    run: list[Point] = []
    """The current L-BFGS-B run's evaluations, its start first."""
    checking = False
    """Whether a run is over and the evaluations are the smoothness check's midpoints."""

    def key(z: np.ndarray) -> tuple[float, ...]:
        return tuple(np.round(z, 12))

    def z_of(p: tuple[float, ...] | list[float] | np.ndarray) -> np.ndarray:
        return np.array([(p[i] - box.lower[i]) / box.width[i] for i in free])

    def full(z: np.ndarray) -> tuple[float, ...]:
        p = list(start)
        for k, i in enumerate(free):
            p[i] = float(box.lower[i] + z[k] * box.width[i])
        return box.clip(p)

    def run_best() -> Point:
        return min(run, key=lambda x: sign * x[1])

    def evaluate(z: np.ndarray) -> tuple[float, np.ndarray]:
        k = key(z)
        if k not in evaluated:
            p = full(z)
            pv = np.asarray(p)
            if not checking and len(run) > 1:
                # Near the run's iterate (its best point: L-BFGS-B only accepts descent) the line
                # search would go on solving near-copies of it.
                q = run_best()[0]
                if np.all(np.abs(pv - q) <= np.maximum(rel_tol * np.abs(q), DEFAULT_ABS_TOL)):
                    raise _StepBelowTolerance

            def gradient_of(sol: Any) -> np.ndarray:
                solved[k] = sol
                return value_gradient(ocp, assessment, sol)

            v, grad = ev(p, gradient_of)
            assert grad is not None
            evaluated[k] = (np.asarray(p, dtype=float), v, grad)
        if not checking and (not run or run[-1] is not evaluated[k]):
            run.append(evaluated[k])  # a point of an earlier run or check too: the path has no gap
        _, v, grad = evaluated[k]
        # In box-normalised coordinates z ∈ [0, 1]: dφ/dz = dφ/dp · width.
        return sign * v, sign * grad[free] * width

    n_before = len(evaluations)
    if not free:
        try:
            ev(tuple(start))  # nothing to move: no gradient needed
        except SearchStopped:
            pass
        return start_result(list(start), list(best["p"]), best["v"], len(evaluations) - n_before, "fixed point",
                            "failed" if failure else "success", failure[0] if failure else "", best["sol"]), True, ""

    def lbfgsb(z0: np.ndarray, first_step: float) -> str:
        """One L-BFGS-B run from z0 on what is left of ``max_evals``; how it stopped."""
        try:
            # Scaled so that the first projected gradient (the components that may move inward) has
            # length ``first_step``: the first run's (1) crosses the box instead of creeping (its
            # curvature is not known yet).
            _, g0 = evaluate(z0)
            inward = np.where(((z0 <= zlo) & (g0 > 0)) | ((z0 >= zhi) & (g0 < 0)), 0.0, g0)
            scale = first_step / max(float(np.linalg.norm(inward)), 1e-12)

            def scaled(z: np.ndarray) -> tuple[float, np.ndarray]:
                f, g = evaluate(z)
                return scale * f, scale * g

            left = max(1, max_evals - (len(evaluations) - n_before))
            res = minimize(scaled, z0, jac=True, method="L-BFGS-B", bounds=list(zip(zlo, zhi, strict=True)),
                           options={"maxfun": left, "gtol": GRADIENT_TOL, "ftol": 1e-10})
            # status 1: L-BFGS-B's limit on evaluations (or iterations) stopped it
            return AT_EVALUATION_LIMIT if res.status == 1 else str(res.message)
        except SearchStopped:
            return "stopped"
        except _StepBelowTolerance:
            return "step below the tolerance on p"

    budget = 0

    def at(p: np.ndarray) -> Point | str:
        """The midpoint's evaluation, or why there is none: the budget is spent or its lower
        level fails (a check solve never fails the search)."""
        nonlocal budget
        z = z_of(p)
        if key(z) not in evaluated:
            if budget == 0:
                return f"the check's {REFINE_BUDGET} midpoint solves were spent"
            budget -= 1
            failed_before = len(failure)
            try:
                evaluate(z)
            except SearchStopped:
                if failure[failed_before:] == ["cancelled"]:
                    raise
                why = failure[failed_before] if len(failure) > failed_before else "no gait"
                del failure[failed_before:]
                return f"the midpoint's evaluation failed ({why})"
        return evaluated[key(z)]

    def known_best() -> Point:
        """The best evaluation with a gradient (a restart's start)."""
        return min(evaluated.values(), key=lambda x: sign * x[1])

    where: Where = points.describe
    z_from = z_of(start)
    ok, why, code = True, "", ""
    zlo, zhi = np.zeros(len(free)), np.ones(len(free))
    """The part of the box the runs keep to: narrowed towards the best point where a step reached no
    gait, widened again halfway towards that step where the answer presses against its edge."""
    below, above = np.full(len(free), -np.inf), np.full(len(free), np.inf)
    """Per free parameter, the nearest z below and above where no gait could be reached."""
    unreachable: list[tuple[tuple[float, ...], str]] = []

    def pressing(answer: Point) -> np.ndarray:
        """The free components where ``answer`` lies on a narrowed edge and φ improves beyond it."""
        z, g = z_of(answer[0]), sign * answer[2][free]
        return ((zhi < 1) & (z >= zhi - 1e-9) & (g < 0)) | ((zlo > 0) & (z <= zlo + 1e-9) & (g > 0))
    for restart in range(MAX_RESTARTS + 1):
        run.clear()
        if key(z_from) in evaluated:
            run.append(evaluated[key(z_from)])
        failed_before, code_before, unreached_before = len(failure), code, len(points.unreached)
        # A restart begins near an optimum the check came upon: BOBYQA's first step, not across the box.
        code = lbfgsb(z_from, 1.0 if restart == 0 or unreachable else DEFAULT_INITIAL_STEP)
        path = list(run)
        if (run and restart < MAX_RESTARTS and len(points.unreached) > unreached_before
                and failure[failed_before:] and failure[failed_before:] != ["cancelled"]):
            # A trial step reached no gait (L-BFGS-B's first step crosses the box): keep to the part of
            # the box between the run's best point and halfway to that step, and run again from the best.
            # Only the components that made most of the step are held: a parameter the step hardly
            # moved is not what left the gaits behind.
            bad, q = z_of(points.unreached[-1]), z_of(run_best()[0])
            moved = np.abs(bad - q) >= 0.5 * float(np.max(np.abs(bad - q)))
            up, down = moved & (bad > q), moved & (bad < q)
            above = np.where(up, np.minimum(above, bad), above)
            below = np.where(down, np.maximum(below, bad), below)
            zhi = np.where(up, np.minimum(zhi, 0.5 * (bad + q)), zhi)
            zlo = np.where(down, np.maximum(zlo, 0.5 * (bad + q)), zlo)
            unreachable.append((points.unreached[-1], failure[failed_before]))
            del failure[failed_before:]
            run_ok, run_why = consistent(path, where=where)  # the steps it did take, checked as any run's
            if not run_ok and ok:
                ok, why = False, run_why
            if not ok and stop_at_doubt:
                break
            z_from = q
            continue
        if restart > 0 and failure[failed_before:] and failure[failed_before:] != ["cancelled"]:
            # A restart that reaches no gait (or no gradient) leaves the checked answer before it standing.
            stopped = failure[failed_before]
            del failure[failed_before:]
            code = code_before
            if ok:
                ok, why = False, f"{NoteKind.stopped} on a restart from a better point: {stopped}"
            break
        if failure:
            ok, why = consistent(path, where=where)
            break
        budget, checking = REFINE_BUDGET, True
        try:
            run_ok, run_why = consistent(path, at, where)
        except SearchStopped:
            run_ok, run_why = consistent(path, where=where)
        checking = False
        if not run_ok and ok:
            ok, why = False, run_why  # the first doubt is the note
        if failure or (not ok and stop_at_doubt):
            break
        answer = run_best()
        if restart < MAX_RESTARTS and np.any(push := pressing(answer)):
            zhi = np.where(push & (zhi < 1), 0.5 * (zhi + np.minimum(above, 1.0)), zhi)
            zlo = np.where(push & (zlo > 0), 0.5 * (zlo + np.maximum(below, 0.0)), zlo)
            z_from = z_of(answer[0])
            continue
        # A check's midpoint better than the run's answer: φ has another local optimum along the
        # path, and the run's answer is not the best point known. L-BFGS-B again from there.
        better = known_best()
        if sign * (answer[1] - better[1]) <= _noise(answer):
            if sign * (answer[1] - best["v"]) <= _noise(answer):
                # As good as the best seen to the lower level's accuracy: the converged point,
                # not a midpoint that may lie degrees away on a flat φ.
                best.update(p=tuple(float(v) for v in answer[0]), v=answer[1], sol=solved[key(z_of(answer[0]))])
            break
        if len(evaluations) - n_before >= max_evals:
            code = AT_EVALUATION_LIMIT
            break
        if restart == MAX_RESTARTS:
            code = f"{MAX_RESTARTS} restarts spent"
            if ok:
                ok, why = False, (f"the smoothness check found {assessment.name} = {better[1]:.6g} at "
                                  f"{points.describe(better[0])}, beyond the answer of the search's last run "
                                  f"({answer[1]:.6g}): φ(g(p)) {NoteKind.several_optima} along the path")
            break
        z_from = z_of(better[0])
    last = evaluated.get(key(z_of(best["p"])))
    if unreachable and not failure and ok and last is not None:
        if np.any(pressing(last)):  # the restarts were spent before the edge stopped pressing
            unreached_p, reason = unreachable[-1]
            ok, why = False, (f"{NoteKind.stopped} short of {points.describe(unreached_p)}, where no gait could be "
                              f"reached ({reason}); its answer lies on the edge of the part of the range it "
                              "could reach")
    n = len(evaluations) - n_before
    status = "failed" if failure else "success"
    return (start_result(list(start), list(best["p"]), best["v"], n, code, status, failure[0] if failure else "",
                         best["sol"]), ok, why)
