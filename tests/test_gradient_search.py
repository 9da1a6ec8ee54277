"""The gradient upper level (solver/bilevel/gradient.py) on analytic functions: its own logic
— the smoothness check and its halving, the stop at BOBYQA's tolerance on p, the first step's
scaling — where the answer is known. The gait's lower level is tested in test_sensitivity.py;
here a closed-form φ(p) and its gradient stand in for it."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from solver.bilevel import gradient
from solver.bilevel.box import Box
from solver.bilevel.solved_points import LowerLevelFailure, Reached
from solver.bilevel.training import StartEvaluator

Phi = Callable[[np.ndarray], float]
Grad = Callable[[np.ndarray], np.ndarray]


class _Solution:
    def __init__(self, p: np.ndarray, value: float, grad: np.ndarray) -> None:
        self.p, self.value, self.grad = p, value, grad
        self.success, self.status, self.reason, self.iterations, self.objective = True, "success", "", 0, value


class _ClosedForm:
    """A lower level whose answer at p is φ(p) (``SolvedPoints``' ``reach``), failing where ``fails``."""

    ocp = None

    def __init__(self, f: Phi, df: Grad, fails: Callable[[np.ndarray], bool] = lambda p: False) -> None:
        self.f, self.df, self.fails, self.solved = f, df, fails, []
        self.unreached: list[tuple[float, ...]] = []

    def reach(self, p: tuple[float, ...]) -> Reached:
        q = np.asarray(p, dtype=float)
        self.solved.append(q)
        if self.fails(q):
            self.unreached.append(tuple(p))
            raise LowerLevelFailure(tuple(p), "no gait there")
        return Reached(_Solution(q, self.f(q), self.df(q)), "warm", 0, [])

    @staticmethod
    def describe(p: Any) -> str:
        return f"p = {[float(v) for v in p]}"


class _Value:
    name = "phi"

    @staticmethod
    def value(sol: Any) -> float:
        return float(sol.value)

    @staticmethod
    def describe() -> dict[str, str]:
        return {"name": "phi"}


@pytest.fixture
def closed_form(monkeypatch: pytest.MonkeyPatch) -> Callable[..., tuple[dict, bool, str, _ClosedForm]]:
    monkeypatch.setattr(gradient, "supports", lambda ocp: True)
    monkeypatch.setattr(gradient, "value_gradient", lambda ocp, a, sol: np.asarray(sol.grad, dtype=float))

    def run(f: Phi, df: Grad, box: Box, start: tuple[float, ...], maximise: bool = False, rel_tol: float = 1e-5,
            fails: Callable[[np.ndarray], bool] = lambda p: False) -> tuple[dict, bool, str, _ClosedForm]:
        lower = _ClosedForm(f, df, fails)
        ev = StartEvaluator(lower, _Value(), maximise, [], 0, start, "gradient", None, None)  # type: ignore[arg-type]
        res, ok, why = gradient.gradient_search(ev, box, start, 30, rel_tol)
        return dict(res), ok, why, lower
    return run


def test_a_check_solve_that_fails_does_not_fail_a_converged_search(closed_form):
    """min cos on [0, 3.5] from 0.5 converges to π, and the smoothness check then asks for the
    midpoint 2.0 of the first step; a lower level that fails there leaves the answer and its
    status as they were (before, the search reported that failure)."""
    f, df = (lambda p: float(np.cos(p[0]))), (lambda p: np.array([-np.sin(p[0])]))
    res, _, _, lower = closed_form(f, df, Box((0.0,), (3.5,)), (0.5,), fails=lambda p: abs(p[0] - 2.0) < 1e-9)
    assert any(abs(q[0] - 2.0) < 1e-9 for q in lower.solved)
    assert res["status"] == "success", res["reason"]
    assert res["p_best"][0] == pytest.approx(math.pi, abs=1e-6)


def test_midpoints_near_the_answer_do_not_end_the_check(closed_form):
    """φ = the larger of two quadratics (a kink) in 2-D with a coarse tolerance on p: the check's
    midpoints land near L-BFGS-B's last points, which must not stop it (they once raised out of
    the search)."""
    rng = np.random.default_rng(0)
    for _ in range(40):
        c, k = rng.uniform(0.2, 0.8, 2), rng.uniform(1.0, 5.0, 2)

        def f(p: np.ndarray, c: np.ndarray = c, k: np.ndarray = k) -> float:
            return float(max(k[0] * (p[0] - c[0]) ** 2 + 0.3 * p[1], k[1] * (p[1] - c[1]) ** 2 + 0.3 * p[0]))

        def df(p: np.ndarray, c: np.ndarray = c, k: np.ndarray = k) -> np.ndarray:
            a, b = k[0] * (p[0] - c[0]) ** 2 + 0.3 * p[1], k[1] * (p[1] - c[1]) ** 2 + 0.3 * p[0]
            return np.array([2 * k[0] * (p[0] - c[0]), 0.3]) if a >= b else np.array([0.3, 2 * k[1] * (p[1] - c[1])])

        start = tuple(rng.uniform(0.1, 1.0, 2))
        res, _, _, _ = closed_form(f, df, Box((0.1, 0.1), (1.0, 1.0)), start, rel_tol=1e-2)
        assert res["status"] == "success", res["reason"]


def test_a_corner_start_with_a_held_component_still_crosses_the_box(closed_form):
    """From the corner (0.1 rad, 80 N·m), φ falls fastest along the angle, which its bound holds;
    along the strength it falls slowly at first and faster later. The first step is scaled by the
    components that can move, so the search reaches 120 N·m (scaled by the whole gradient, its
    first step moved the strength by 4e-4 N·m, and the stop at the tolerance on p ended it there)."""
    f = (lambda p: float(5 * p[0] - 5e-7 * (p[1] - 80) - 0.01 * ((p[1] - 80) / 40) ** 2))
    df = (lambda p: np.array([5.0, -5e-7 - 0.02 * (p[1] - 80) / 1600]))
    res, ok, _, _ = closed_form(f, df, Box((0.1, 80.0), (0.5, 120.0)), (0.1, 80.0))
    assert res["status"] == "success" and ok
    assert res["p_best"] == pytest.approx([0.1, 120.0])


@pytest.mark.parametrize(("lo", "hi", "smooth"), [
    (0.0, 3.0, True),     # sin: fails on the whole step, agrees on the halves
    (-1.0, 3.0, False),   # |x|, the kink at a quarter of the step: the centre of a half, where it hides
    (-1.0, 2.0, False),   # |x|, the kink at a third
])
def test_halving_tells_a_long_smooth_step_from_a_kink(lo, hi, smooth):
    f, df = (math.sin, math.cos) if smooth else (abs, lambda x: math.copysign(1.0, x))
    midpoints = []

    def at(p: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        midpoints.append(float(p[0]))
        return p, f(float(p[0])), np.array([df(float(p[0]))])

    ends = [at(np.array([lo])), at(np.array([hi]))]
    assert not gradient.consistent(ends)[0]
    midpoints.clear()
    ok, why = gradient.consistent(ends, at)
    assert ok == smooth, why
    assert midpoints and midpoints[0] == (lo + hi) / 2


def _sensitivities_everywhere(monkeypatch: pytest.MonkeyPatch) -> None:
    """The closed-form lower level stands in for the gait OCP: its gradient is the solution's own."""
    import solver.ocp.sensitivity as sensitivity

    monkeypatch.setattr(gradient, "supports", lambda ocp: True)
    monkeypatch.setattr(gradient, "value_gradient", lambda ocp, a, sol: np.asarray(sol.grad, dtype=float))
    monkeypatch.setattr(sensitivity, "supports", lambda ocp: True)


def test_a_gradient_step_that_reaches_no_gait_is_taken_back_and_the_search_goes_on(monkeypatch):
    """min cos on [0, 5] from 0.5, no gait beyond 4.5: L-BFGS-B's first step (to 5) fails; the
    search keeps to [0, 2.75], presses against 2.75, widens to 3.875 and finds π there, with
    either method and no doubt. With no gait beyond 3, π lies out of reach: the answer is 3 or
    so, said to be where the search stopped short of no gait, and 'auto' hands over to BOBYQA."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import _one_start
    from solver.summaries import UpperLevel

    _sensitivities_everywhere(monkeypatch)
    f, df = (lambda p: float(np.cos(p[0]))), (lambda p: np.array([-np.sin(p[0])]))
    box = Box((0.0,), (5.0,))
    for method in ("auto", "gradient"):
        ocp = _ClosedFormOCP(f, df, fails=lambda p: p[0] > 4.5)
        points = SolvedPoints(ocp, [ocp.solve((0.5,), None)], None)  # type: ignore[arg-type]
        run = _one_start(points, _Value(), box, (0.5,), False, [], 0, 1e-5, 60, 0.1, None, None,  # type: ignore[arg-type]
                         method)
        assert run["status"] == "success" and run["method"] == UpperLevel.gradient, (method, run["reason"])
        assert run["p_best"][0] == pytest.approx(math.pi, abs=1e-3) and run["method_note"] == ""
        assert points.unreached == [(5.0,)]
    ocp = _ClosedFormOCP(f, df, fails=lambda p: p[0] > 3.0)
    points = SolvedPoints(ocp, [ocp.solve((0.5,), None)], None)  # type: ignore[arg-type]
    run = _one_start(points, _Value(), box, (0.5,), False, [], 0, 1e-5, 60, 0.1, None, None,  # type: ignore[arg-type]
                     "gradient")
    assert run["status"] == "success" and 2.7 < run["p_best"][0] <= 3.0, run
    assert gradient.NoteKind.of(run["method_note"]) == gradient.NoteKind.stopped, run["method_note"]
    assert "could not be solved" in run["method_note"]
    run = _one_start(points, _Value(), box, (0.5,), False, [], 0, 1e-5, 60, 0.1, None, None,  # type: ignore[arg-type]
                     "auto")
    assert run["method"] == UpperLevel.gradient_then_bobyqa and "could not be solved" in run["method_note"]


def test_auto_does_not_try_again_where_the_start_itself_has_no_gait(monkeypatch):
    """No gait at the start: the gradient search fails at its first point, and 'auto' does not
    start BOBYQA there again (it would solve the same start twice and call it a failed step)."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import _one_start
    from solver.summaries import UpperLevel

    _sensitivities_everywhere(monkeypatch)
    ocp = _ClosedFormOCP(lambda p: float(np.cos(p[0])), lambda p: np.array([-np.sin(p[0])]), fails=lambda p: p[0] < 0.6)
    points = SolvedPoints(ocp, [ocp.solve((1.0,), None)], None)  # type: ignore[arg-type]
    evaluations: list = []
    run = _one_start(points, _Value(), Box((0.0,), (5.0,)), (0.5,), False, evaluations, 0, 1e-5, 60, 0.1,  # type: ignore[arg-type]
                     None, None, "auto")
    assert run["status"] == "failed" and run["method"] == UpperLevel.gradient
    assert points.unreached == [(0.5,)] and evaluations == []


def test_auto_runs_bobyqa_as_alone_where_the_gradients_step_onto_another_branch(monkeypatch):
    """max of φ on [0, 3] from 0: two branches of the lower level, φ = p on the lower one and
    p − 1.5 past 1 on the upper one, which only a warm start from a gait on it, or a jump of more
    than 2.5 from the lower one, reaches: the gradient's first step (to 3) lands on it, BOBYQA's
    short steps never do. The values disagree with the gradients, and 'auto' runs
    BOBYQA as it would alone (it used to go on from the best point with every solved gait, so
    warm starts from the upper branch kept it there): BOBYQA's answer, 3 on the lower branch."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import _one_start
    from solver.summaries import UpperLevel

    _sensitivities_everywhere(monkeypatch)

    class _TwoBranches(_ClosedFormOCP):
        def solve(self, p: tuple[float, ...], guess: Any) -> _Solution:
            upper = p[0] > 1.0 and guess is not None and (getattr(guess, "upper", False) or p[0] - guess.p[0] > 2.5)
            sol = super().solve(p, guess)
            if upper:
                sol.value = sol.objective = p[0] - 1.5
            sol.upper = upper  # type: ignore[attr-defined]
            return sol

    ocp = _TwoBranches(lambda p: float(p[0]), lambda p: np.array([1.0]), fails=lambda p: False)
    alone = _one_start(SolvedPoints(ocp, [ocp.solve((0.0,), None)], None), _Value(), Box((0.0,), (3.0,)),  # type: ignore[arg-type]
                       (0.0,), True, [], 0, 1e-5, 60, 0.1, None, None, "bobyqa")
    assert alone["p_best"][0] == pytest.approx(3.0) and alone["value_best"] == pytest.approx(3.0)
    run = _one_start(SolvedPoints(ocp, [ocp.solve((0.0,), None)], None), _Value(), Box((0.0,), (3.0,)),  # type: ignore[arg-type]
                     (0.0,), True, [], 0, 1e-5, 60, 0.1, None, None, "auto")
    assert run["method"] == UpperLevel.gradient_then_bobyqa and "not smooth" in run["method_note"]
    assert run["p_best"][0] == pytest.approx(3.0) and run["value_best"] == pytest.approx(3.0)
    assert "had reached" not in run["method_note"]  # the gradient's 1.5 is not beyond BOBYQA's 3


class _ClosedFormOCP:
    """A ``ParametricOCP`` whose solution at p is φ(p), none where ``fails``: the real
    ``SolvedPoints`` (warm start, homotopy) over it."""

    def __init__(self, f: Phi, df: Grad, fails: Callable[[np.ndarray], bool]) -> None:
        self.f, self.df, self.fails = f, df, fails

    def check_p(self, p: tuple[float, ...]) -> None:
        pass

    def solve(self, p: tuple[float, ...], guess: Any) -> _Solution:
        q = np.asarray(p, dtype=float)
        sol = _Solution(q, self.f(q), self.df(q))
        sol.p, sol.p_deg, sol.wall_s = list(p), [math.degrees(v) for v in p], 0.0
        if self.fails(q):
            sol.success, sol.status, sol.reason = False, "failed", "no gait there"
        return sol


def test_a_step_that_fails_for_one_parameter_does_not_hold_the_other(monkeypatch):
    """min cos(p₀) + (p₁ − 0.8)² on [0, 5] × [0, 1] from (0.5, 0.5), no gait beyond p₀ = 4.5: the first
    step fails for p₀'s sake alone; p₁, which it moved a little, stays free to reach 0.8."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import _one_start
    from solver.summaries import UpperLevel

    _sensitivities_everywhere(monkeypatch)
    ocp = _ClosedFormOCP(lambda p: float(np.cos(p[0]) + (p[1] - 0.8) ** 2),
                         lambda p: np.array([-np.sin(p[0]), 2 * (p[1] - 0.8)]), fails=lambda p: p[0] > 4.5)
    points = SolvedPoints(ocp, [ocp.solve((0.5, 0.5), None)], None)  # type: ignore[arg-type]
    run = _one_start(points, _Value(), Box((0.0, 0.0), (5.0, 1.0)), (0.5, 0.5), False, [], 0, 1e-5, 60, 0.1,  # type: ignore[arg-type]
                     None, None, "gradient")
    assert run["status"] == "success" and run["method"] == UpperLevel.gradient, run["reason"]
    assert run["p_best"] == pytest.approx([math.pi, 0.8], abs=1e-3) and run["method_note"] == ""
    assert len(points.unreached) == 1


def test_lower_level_solves_count_the_ones_that_found_no_gait(monkeypatch):
    """min cos on [0, 5] from 0.5, no gait beyond 4.5, through ``search`` and the real
    ``SolvedPoints``: 'auto''s first gradient step (to 5) finds no gait, the search takes it back
    and finds π. That attempt makes no evaluation, yet it is a lower-level solve, and its homotopy
    steps are homotopy solves (before, both counts left them out)."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import search

    monkeypatch.setattr(gradient, "value_gradient", lambda ocp, a, sol: np.asarray(sol.grad, dtype=float))
    import solver.ocp.sensitivity as sensitivity
    monkeypatch.setattr(sensitivity, "supports", lambda ocp: True)
    monkeypatch.setattr(gradient, "supports", lambda ocp: True)
    f, df = (lambda p: float(np.cos(p[0]))), (lambda p: np.array([-np.sin(p[0])]))
    ocp = _ClosedFormOCP(f, df, fails=lambda p: p[0] > 4.5)
    start = ocp.solve((0.5,), None)
    points = SolvedPoints(ocp, [start], None)  # type: ignore[arg-type]
    res = search(points, _Value(), Box((0.0,), (5.0,)), (0.5,), maximise=False, method="auto")  # type: ignore[arg-type]
    s = res.summary()
    assert s["status"] == "success" and s["p_best"][0] == pytest.approx(math.pi, abs=1e-3)
    assert points.unreached == [(5.0,)]
    # the evaluations solved, and the one that found no gait
    solved = sum(e["route"] != "memory" for e in s["evaluations"])
    assert s["method"] == "gradient" and s["lower_level_failures"] == 1 and s["lower_level_solves"] == solved + 1
    # every homotopy step was on the way to 5 (two homotopies of two steps, halved), none evaluated
    assert all(e["homotopy_solves"] == 0 for e in s["evaluations"]) and s["homotopy_solves"] == 8


def test_a_search_stopped_by_its_evaluation_limit_says_so(monkeypatch):
    """L-BFGS-B stopped by max_evals reports the same words as BOBYQA's limit (the report and the
    CLI warn on them), not scipy's message."""
    from solver.bilevel.training import AT_EVALUATION_LIMIT

    monkeypatch.setattr(gradient, "supports", lambda ocp: True)
    monkeypatch.setattr(gradient, "value_gradient", lambda ocp, a, sol: np.asarray(sol.grad, dtype=float))
    f = (lambda p: float(np.sum((p - 0.3) ** 4 + np.sin(3 * p))))
    df = (lambda p: 4 * (p - 0.3) ** 3 + 3 * np.cos(3 * p))
    lower = _ClosedForm(f, df)
    ev = StartEvaluator(lower, _Value(), False, [], 0, (2.0, 2.0), "gradient", None, None)  # type: ignore[arg-type]
    res, _, _ = gradient.gradient_search(ev, Box((-2.0, -2.0), (2.0, 2.0)), (2.0, 2.0), 2)
    assert res["nlopt_result"] == AT_EVALUATION_LIMIT and res["status"] == "success"



class _TwoBranchOCP(_ClosedFormOCP):
    """φ = p on the lower branch; p + ``offset`` past 1 on the upper one (−1.5: below), reached only
    from a gait on it or by a jump of more than 2.5 from the lower one (the gradient's first step
    across [0, 3])."""

    def __init__(self, offset: float = -1.5) -> None:
        super().__init__(lambda p: float(p[0]), lambda p: np.array([1.0]), fails=lambda p: False)
        self.offset = offset

    def solve(self, p: tuple[float, ...], guess: Any) -> _Solution:
        upper = p[0] > 1.0 and guess is not None and (getattr(guess, "upper", False) or p[0] - guess.p[0] > 2.5)
        sol = super().solve(p, guess)
        if upper:
            sol.value = sol.objective = p[0] + self.offset
        sol.upper = upper  # type: ignore[attr-defined]
        return sol


def test_after_autos_fallback_later_starts_find_bobyqas_gait(monkeypatch):
    """Two starts, 0 and 3, on the two-branch lower level: the first's gradient lands on the upper
    branch at 3 and falls back to BOBYQA, which solves the lower branch's gait at 3. The second
    start, at 3, must find BOBYQA's gait there, not the gradient's (both are in memory at one p),
    so both starts agree on 3, as BOBYQA's do."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import search

    _sensitivities_everywhere(monkeypatch)
    results = {}
    for method in ("bobyqa", "auto"):
        ocp = _TwoBranchOCP()
        points = SolvedPoints(ocp, [ocp.solve((0.0,), None)], None)  # type: ignore[arg-type]
        res = search(points, _Value(), Box((0.0,), (3.0,)), (0.0,), True, [(0.0,), (3.0,)],  # type: ignore[arg-type]
                     method=method)
        results[method] = res
        assert [st["value_best"] for st in res.starts] == pytest.approx([3.0, 3.0]), (method, res.starts)
        assert res.agree
    assert results["auto"].value_best == pytest.approx(results["bobyqa"].value_best)


def test_autos_note_says_where_the_gradients_path_found_more(monkeypatch):
    """The other branch above (φ = p + 2 past 1): the gradient reaches 5 at 3, BOBYQA alone 3 on the
    lower branch. 'auto' reports BOBYQA's answer, and its note says what the gradient's path found."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import AT_EVALUATION_LIMIT, _one_start

    _sensitivities_everywhere(monkeypatch)
    ocp = _TwoBranchOCP(offset=2.0)
    run = _one_start(SolvedPoints(ocp, [ocp.solve((0.0,), None)], None), _Value(), Box((0.0,), (3.0,)),  # type: ignore[arg-type]
                     (0.0,), True, [], 0, 1e-5, 60, 0.1, None, None, "auto")
    assert run["value_best"] == pytest.approx(3.0)
    assert "the gradient's path had reached phi = 5 at p = [3.0], beyond BOBYQA's 3" in run["method_note"]
    assert "another of the gait's local forms" in run["method_note"] and "evaluation limit" not in run["method_note"]
    short = _one_start(SolvedPoints(ocp, [ocp.solve((0.0,), None)], None), _Value(), Box((0.0,), (3.0,)),  # type: ignore[arg-type]
                       (0.0,), True, [], 0, 1e-5, 6, 0.1, None, None, "auto")
    assert short["nlopt_result"] == AT_EVALUATION_LIMIT and short["value_best"] < 5.0
    assert "BOBYQA stopped at its evaluation limit (6) before converging" in short["method_note"], short["method_note"]


@pytest.mark.parametrize("broken", [
    lambda ocp, sol: (_ for _ in ()).throw(RuntimeError("NaN detected for output jac_g")),
    lambda ocp, sol: np.array([math.nan, 1.0]),
    lambda ocp, sol: np.array([math.inf, 1.0]),
])
def test_a_gradient_that_cannot_be_had_is_gradient_unavailable(monkeypatch, broken):
    """value_gradient turns a numerical failure of the sensitivities, or a gradient that is not
    finite, into GradientUnavailable (before, a RuntimeError went out of the search, and a NaN
    gradient became a NaN step and a ValueError at check_p)."""
    from solver.bilevel.training import GradientUnavailable

    class _Objective:
        name = "objective"

    monkeypatch.setattr(gradient, "objective_gradient", broken)
    with pytest.raises(GradientUnavailable):
        gradient.value_gradient(None, _Objective(), None)  # type: ignore[arg-type]


def test_auto_goes_on_with_bobyqa_where_a_gradient_cannot_be_computed(monkeypatch):
    """min cos on [0, 5] from 0.5, the gradient not to be had beyond 4.0: L-BFGS-B's first step
    (to 5) has a gait but no gradient. 'auto' runs BOBYQA and finds π; 'gradient' fails, saying
    where and why; the gait at 5 is an evaluation either way."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import GradientUnavailable, _one_start
    from solver.summaries import UpperLevel

    _sensitivities_everywhere(monkeypatch)

    def value_gradient(ocp: Any, a: Any, sol: Any) -> np.ndarray:
        if sol.p[0] > 4.0:
            raise GradientUnavailable("LinAlgError: Singular matrix")
        return np.asarray(sol.grad, dtype=float)

    monkeypatch.setattr(gradient, "value_gradient", value_gradient)
    f, df = (lambda p: float(np.cos(p[0]))), (lambda p: np.array([-np.sin(p[0])]))
    for method, status in (("auto", "success"), ("gradient", "failed")):
        ocp = _ClosedFormOCP(f, df, fails=lambda p: False)
        points = SolvedPoints(ocp, [ocp.solve((0.5,), None)], None)  # type: ignore[arg-type]
        evaluations: list = []
        run = _one_start(points, _Value(), Box((0.0,), (5.0,)), (0.5,), False, evaluations, 0, 1e-5, 60, 0.1,  # type: ignore[arg-type]
                         None, None, method)
        assert run["status"] == status, (method, run["reason"])
        assert any(e["p"] == [5.0] and e["gradient"] is None for e in evaluations)
        if method == "auto":
            assert run["method"] == UpperLevel.gradient_then_bobyqa
            assert gradient.NoteKind.of(run["method_note"]) == gradient.NoteKind.stopped
            assert "could not be computed: LinAlgError" in run["method_note"]
            assert run["p_best"][0] == pytest.approx(math.pi, abs=1e-3)
    assert run["reason"] == "the sensitivities at p = [5.0] could not be computed: LinAlgError: Singular matrix"


def test_a_fixed_point_that_is_cancelled_is_a_failed_start_not_an_exception(monkeypatch):
    """Every parameter held (a zero-width box): the one evaluation sits outside the optimiser, and a
    cancel there used to raise out of the search; now the start fails, saying 'cancelled'."""
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import _one_start

    _sensitivities_everywhere(monkeypatch)
    f, df = (lambda p: float(np.cos(p[0]))), (lambda p: np.array([-np.sin(p[0])]))
    for method in ("bobyqa", "gradient"):
        ocp = _ClosedFormOCP(f, df, fails=lambda p: False)
        points = SolvedPoints(ocp, [ocp.solve((0.5,), None)], None)  # type: ignore[arg-type]
        run = _one_start(points, _Value(), Box((0.5,), (0.5,)), (0.5,), False, [], 0, 1e-5, 60, 0.1,  # type: ignore[arg-type]
                         None, lambda: True, method)
        assert run["status"] == "failed" and run["reason"] == "cancelled", method
        ok = _one_start(points, _Value(), Box((0.5,), (0.5,)), (0.5,), False, [], 0, 1e-5, 60, 0.1,  # type: ignore[arg-type]
                        None, None, method)
        assert ok["status"] == "success" and ok["value_best"] == pytest.approx(math.cos(0.5)), method


def test_a_check_that_cannot_go_on_is_unconfirmed_not_a_kink():
    """sin on [0, 3] disagrees with its gradients over the whole step and agrees on the halves; where
    the midpoint cannot be solved, the check says it could not confirm smoothness, not that φ is
    not smooth (the report then speaks of no switch of the gait's constraints)."""
    def at(p: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        return p, math.sin(float(p[0])), np.array([math.cos(float(p[0]))])

    ends = [at(np.array([0.0])), at(np.array([3.0]))]
    ok, why = gradient.consistent(ends, lambda p: "the midpoint's evaluation failed (no gait)")
    assert not ok and gradient.NoteKind.of(why) == gradient.NoteKind.unconfirmed
    assert why.endswith("could not be confirmed smooth: the midpoint's evaluation failed (no gait)")
    assert gradient.NoteKind.of(gradient.consistent(ends)[1]) == gradient.NoteKind.not_smooth
    assert gradient.NoteKind.of("") is None


def test_box_clip_refuses_a_nan():
    """min(max(nan, lo), hi) is nan: clip names the field instead of passing it to the lower level."""
    with pytest.raises(ValueError, match="^p: every component must be finite"):
        Box((0.0, 0.0), (1.0, 1.0)).clip([math.nan, 0.5])
    assert Box((0.0,), (1.0,)).clip([2.0]) == (1.0,)


def test_a_failed_homotopy_keeps_every_gait_it_converged_to():
    """No gait beyond 4.5: the homotopy 0.5 → 5 fails, and every gait it did converge to stays in
    memory for later warm starts (the last one used to be dropped)."""
    from solver.bilevel.solved_points import SolvedPoints

    ocp = _ClosedFormOCP(lambda p: float(np.cos(p[0])), lambda p: np.array([-np.sin(p[0])]), fails=lambda p: p[0] > 4.5)
    converged: list[float] = []
    solve = ocp.solve

    def recording(p: tuple[float, ...], guess: Any) -> _Solution:
        sol = solve(p, guess)
        if sol.success:
            converged.append(float(p[0]))
        return sol

    ocp.solve = recording  # type: ignore[method-assign]
    points = SolvedPoints(ocp, [solve((0.5,), None)], None)  # type: ignore[arg-type]
    with pytest.raises(LowerLevelFailure):
        points.reach((5.0,))
    assert converged and sorted(converged) == sorted(float(s.p[0]) for s in points.solutions[1:])


def test_a_better_check_midpoint_restarts_the_search_there(closed_form):
    """min φ = −x³ + 1.95x² − 1.08x on [0, 1] from 0 (its interior minimum at 0.4, φ −0.184):
    L-BFGS-B's first step crosses to 1 (φ −0.13, the gradient pointing out of the box: converged),
    yet the check's midpoints are better (0.5: −0.1775). The search runs again from the best of
    them and converges to 0.4 (before, the best midpoint was reported as the answer, with the
    gradient far from zero: a child's best treatment came out 2° from BOBYQA's)."""
    f = (lambda p: float(-p[0] ** 3 + 1.95 * p[0] ** 2 - 1.08 * p[0]))
    df = (lambda p: np.array([-3 * p[0] ** 2 + 3.9 * p[0] - 1.08]))
    res, ok, why, lower = closed_form(f, df, Box((0.0,), (1.0,)), (0.0,))
    assert res["status"] == "success" and ok, why
    assert res["p_best"][0] == pytest.approx(0.4, abs=1e-4) and res["value_best"] == pytest.approx(-0.184)
    assert any(abs(q[0] - 1.0) < 1e-12 for q in lower.solved)  # the first run did end on the edge


def test_a_restart_that_reaches_no_gait_keeps_the_checked_answer(closed_form):
    """As above, but no gait between 0.39 and 0.41: the restart from the better midpoint fails on
    its way to 0.4. The start keeps its best checked point and succeeds, with a note that stops
    'auto' there (before, the failed restart failed the whole start)."""
    f = (lambda p: float(-p[0] ** 3 + 1.95 * p[0] ** 2 - 1.08 * p[0]))
    df = (lambda p: np.array([-3 * p[0] ** 2 + 3.9 * p[0] - 1.08]))
    res, ok, why, _ = closed_form(f, df, Box((0.0,), (1.0,)), (0.0,), fails=lambda p: 0.39 < p[0] < 0.41)
    assert res["status"] == "success", res["reason"]
    assert not ok and gradient.NoteKind.of(why) == gradient.NoteKind.stopped and "on a restart" in why
    assert res["value_best"] < -0.13  # better than the edge the first run ended on


def test_restarts_are_bounded(closed_form):
    """φ = sin(40x) + 0.1x on [0, 1]: local minima everywhere; after MAX_RESTARTS runs a better
    midpoint still standing is 'several local optima' (or the evaluations run out first), never a
    loop without end."""
    f = (lambda p: float(math.sin(40 * p[0]) + 0.1 * p[0]))
    df = (lambda p: np.array([40 * math.cos(40 * p[0]) + 0.1]))
    res, ok, why, lower = closed_form(f, df, Box((0.0,), (1.0,)), (0.5,))
    assert res["status"] == "success" and len(lower.solved) <= 30 + 1
    if res["nlopt_result"] == f"{gradient.MAX_RESTARTS} restarts spent":
        assert not ok and gradient.NoteKind.of(why) == gradient.NoteKind.several_optima
