"""The rocket car (6.9)–(6.11): numerical answers against the closed forms of Section 6.3.2."""

import math

import numpy as np
import pytest

from solver.problems.rocket_car import (
    RocketCar,
    classical_feasible,
    t_classical,
    t_nominal,
    t_training,
)
from solver.problems.rocket_car_robust import analyse_rocket_car

# 64 piecewise-constant controls: the discretised T is within 0.05 % of (6.12) and never below
# it (the discrete controls are a subset of L∞), so a wrong model cannot pass these bounds.
REL = 1e-3


@pytest.fixture(scope="module")
def car():
    return RocketCar(64)


@pytest.fixture(scope="module")
def car2():
    return RocketCar(64, scenarios=2)


def feasibility_margin(pl, pu):
    return pl + 8 / (10 + 8 / (10 - pl) + 8 / (10 + pl)) - pu


def test_closed_forms_agree_with_each_other():
    for p in np.linspace(0, 9, 19):
        # A degenerate box: the classical and the Training Approach coincide with (6.12).
        assert t_classical(p, p) == pytest.approx(t_nominal(p), rel=1e-12)
        assert t_training(p, p) == t_nominal(p)
    # Fig. 6.1's example p = 3: T* = 2.5 + 40/91.
    assert t_nominal(3.0) == pytest.approx(2.5 + 40 / 91)
    # The smallest root of g really is a root, and T_minmax ≥ T_maxmin (Prop. 6.2).
    for pl, pu in [(2.7, 3.3), (0.0, 0.5), (5.0, 5.4), (8.0, 8.3)]:
        y = t_classical(pl, pu)
        g = -0.5 * (pu - pl) * y**2 + 4 * y - 8 / (10 - pl) - 8 / (10 + pl) - 10
        assert abs(g) < 1e-9
        assert y > t_training(pl, pu)


@pytest.mark.parametrize("p", [0.0, 1.5, 3.0, 4.5, 6.0, 7.5, 9.0])
def test_nominal_matches_6_12_and_its_control(car, p):
    s = car.solve(p)
    assert s.success, s.reason
    T = t_nominal(p)
    assert T - 1e-6 <= s.T <= T * (1 + REL)
    x = np.asarray(s.x[0])
    # Constraints (6.9d–f) hold on the solution.
    assert x[:, 1].max() <= 4 + 1e-6 and x[-1, 0] >= 10 - 1e-6 and x[-1, 1] <= 1e-6
    # Bang – singular (u = p) – bang, Section 6.3.2.
    u = np.asarray(s.u)
    t = (np.arange(64) + 0.5) / 64
    t1, t2 = 4 / ((10 - p) * T), 1 - 4 / ((10 + p) * T)
    assert np.allclose(u[t < t1 - 1 / 32], 10, atol=1e-4)
    assert np.allclose(u[(t > t1 + 1 / 32) & (t < t2 - 1 / 32)], p, atol=1e-3)
    assert np.allclose(u[t > t2 + 1 / 32], -10, atol=1e-4)


BOXES = [(0.0, 0.3), (0.0, 0.6), (1.0, 1.5), (2.7, 3.3), (3.0, 3.4), (4.0, 4.2), (5.0, 5.4), (6.0, 6.5),
         (7.0, 7.3), (8.5, 8.8), (0.0, 1.0), (2.0, 3.5), (3.0, 4.0), (5.0, 6.0), (0.0, 9.0), (8.0, 9.0)]


@pytest.mark.parametrize(("pl", "pu"), BOXES)
def test_classical_against_closed_form(car2, pl, pu):
    margin = feasibility_margin(pl, pu)
    assert abs(margin) > 0.03, "keep the test boxes away from the feasibility boundary"
    s = car2.solve([pl, pu])
    assert classical_feasible(pl, pu) == (margin > 0)
    if margin > 0:
        assert s.success, s.reason
        T = t_classical(pl, pu)
        assert T - 1e-6 <= s.T <= T * (1 + 3 * REL)
        # Prop. 6.2: the classical worst case is never better than the Training Approach's.
        assert s.T >= t_training(pl, pu)
        # Feasible for every p in Ω_p, not only at the two scenarios: x is affine in p.
        u = np.asarray(s.u)
        for p in np.linspace(pl, pu, 7):
            vel = np.concatenate([[0.0], np.cumsum(s.T * (u - p) / 64)])
            pos = np.concatenate([[0.0], np.cumsum(s.T / 64 * vel[:-1] + 0.5 * (s.T / 64) ** 2 * (u - p))])
            assert vel.max() <= 4 + 1e-6 and pos[-1] >= 10 - 1e-6 and vel[-1] <= 1e-6
    else:
        assert s.status == "infeasible", s.reason


@pytest.mark.parametrize(("pl", "pu"), [(0.0, 9.0), (2.7, 3.3), (3.0, 4.0), (6.0, 8.0)])
def test_training_worst_case_is_the_upper_end(pl, pu):
    r = analyse_rocket_car(pl, pu, "training")
    assert r["status"] == "success"
    assert r["p_worst"] == pytest.approx(pu, abs=1e-4)
    assert t_nominal(pu) - 1e-6 <= r["T"] <= t_nominal(pu) * (1 + REL)
    assert r["lower_level_solves"] <= 23
    assert all(e["status"] == "success" for e in r["evaluations"])


def test_classical_reports_gap_and_emptiness():
    r = analyse_rocket_car(2.7, 3.3, "classical", samples=3)
    assert r["feasible"] and r["gap_to_training"] > 1.3 and r["gap_closed_form"] == pytest.approx(1.403, abs=1e-3)
    r = analyse_rocket_car(0.0, 9.0, "classical")
    assert not r["feasible"] and r["T"] is None and r["feasible_closed_form"] is False


@pytest.mark.parametrize(
    ("args", "field"),
    [((3.0, 2.0), "lower"), ((-1.0, 2.0), "lower"), ((1.0, 9.5), "upper"), ((math.nan, 2.0), "lower")],
)
def test_bad_boxes_name_the_field(args, field):
    with pytest.raises(ValueError, match=field):
        analyse_rocket_car(*args, "training")


def test_bad_approach_and_p():
    with pytest.raises(ValueError, match="approach"):
        analyse_rocket_car(1.0, 2.0, "robust")
    with pytest.raises(ValueError, match="p"):
        RocketCar(8).solve(12.0)


def test_a_lower_level_that_cannot_be_reached_fails_the_search_with_its_reason(car):
    """IPOPT really fails here (two iterations allowed): the point is reported, not dropped."""
    from solver.bilevel.assessment import OBJECTIVE
    from solver.bilevel.box import Box
    from solver.bilevel.solved_points import SolvedPoints
    from solver.bilevel.training import search

    start = car.solve(3.0)
    points = SolvedPoints(RocketCar(64, max_iter=2), [start], max_step=0.5)
    res = search(points, OBJECTIVE, Box((2.0,), (4.0,)), (3.0,), maximise=True)
    assert res.status == "failed"
    assert "could not be solved" in res.reason and "Maximum_Iterations_Exceeded" in res.reason
    assert res.evaluations[0]["route"] == "memory"
