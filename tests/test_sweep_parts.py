"""A sweep in parts (solver.bilevel.sweep.walk): parts that claim one point at a time cover the
grid exactly once, whatever their speeds, and find the same answers as one part."""

import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from solver.bilevel.assessment import OBJECTIVE
from solver.bilevel.box import Box
from solver.bilevel.solved_points import SolvedPoints
from solver.bilevel.sweep import sweep, walk
from solver.problems.rocket_car import RocketCar, t_nominal


@given(n=st.integers(0, 60), parts=st.integers(1, 7), schedule=st.lists(st.integers(0, 6), max_size=200))
@settings(max_examples=300, deadline=None)
def test_claiming_parts_cover_the_grid_once_at_any_speeds(n, parts, schedule):
    """``schedule`` says which part moves next (the rest run to the end in turn). A part walks
    each of its runs until a point is taken, then goes on with its next run."""
    owner: dict[int, int] = {}
    runs = [walk(n, k, parts) for k in range(parts)]
    at = [[0, 0] for _ in range(parts)]  # (run, position in it)

    def step(k: int) -> bool:
        """One claim attempt of part k; False once it has no run left."""
        r, c = at[k]
        if r >= len(runs[k]):
            return False
        if c >= len(runs[k][r]) or runs[k][r][c] in owner:
            at[k] = [r + 1, 0]
            return True
        owner[runs[k][r][c]] = k
        at[k][1] += 1
        return True

    for k in schedule:
        step(k % parts)
    for k in range(parts):
        while step(k):
            pass
    assert sorted(owner) == list(range(n))
    for k in range(parts):  # a part's points in each run are the start of that run
        for run in runs[k]:
            mine = [i for i in run if owner.get(i) == k]
            assert mine == run[:len(mine)]


def test_each_part_walks_its_segment_forward_then_the_others_back():
    assert walk(10, 0, 1) == [list(range(10))]
    assert walk(10, 0, 2) == [[0, 1, 2, 3, 4], [9, 8, 7, 6, 5]]
    assert walk(10, 1, 2) == [[5, 6, 7, 8, 9], [4, 3, 2, 1, 0]]
    assert walk(9, 1, 3) == [[3, 4, 5], [8, 7, 6], [2, 1, 0]]
    assert walk(2, 2, 3) == [[1], [0]]  # an empty segment is no run
    with pytest.raises(ValueError, match="parts"):
        walk(9, 3, 3)


def test_a_sweep_in_parts_needs_claims():
    car = RocketCar(16)
    with pytest.raises(ValueError, match="claim"):
        sweep(SolvedPoints(car, [car.solve(3.0)], 0.5), OBJECTIVE, Box((2.0,), (4.0,)), 5, part=(0, 2))


def test_two_parts_in_lock_step_share_a_rocket_car_sweep():
    """Two threads take turns (one IPOPT solve at a time): each walks its half forward, the one
    done first takes what is left of the other's from its end, and the answers are (6.12)'s, as
    in one part."""
    car = RocketCar(64)
    box, n = Box((2.0,), (4.0,)), 9
    one = sweep(SolvedPoints(car, [car.solve(3.0)], 0.5), OBJECTIVE, box, n)
    start = car.solve(3.0)
    owner: dict[int, int] = {}
    turn = threading.Condition()
    baton: dict[str, object] = {"holder": None, "held": [False, False], "done": [False, False]}

    def claim_for(k: int):
        def claim(i: int) -> bool:
            with turn:  # hand the baton over after a solve, then wait for it
                if baton["held"][k]:
                    baton["holder"] = None if baton["done"][1 - k] else 1 - k
                    baton["held"][k] = False
                    turn.notify_all()
                turn.wait_for(lambda: baton["holder"] in (None, k))
                baton["holder"], baton["held"][k] = k, True
            if i in owner:
                return False
            owner[i] = k
            return True
        return claim

    results: dict[int, object] = {}

    def run(k: int) -> None:
        try:
            results[k] = sweep(SolvedPoints(car, [start], 0.5), OBJECTIVE, box, n, part=(k, 2), claim=claim_for(k))
        finally:
            with turn:
                if baton["held"][k]:
                    baton["holder"] = None
                baton["done"][k] = True
                turn.notify_all()

    threads = [threading.Thread(target=run, args=(k,)) for k in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    got = sorted((q for r in results.values() for q in r.points), key=lambda q: q.index)
    assert [q.index for q in got] == list(range(n))
    assert {len(results[0].points), len(results[1].points)} == {4, 5}
    assert [q.index for q in results[0].points] == [0, 1, 2, 3, 8]  # its half, then the other's last
    assert [q.index for q in results[1].points] == [4, 5, 6, 7]
    for q, r in zip(got, one.points, strict=True):
        assert q.p == r.p and q.status == "success"
        assert q.value == pytest.approx(r.value, rel=1e-6)
        assert q.value == pytest.approx(t_nominal(q.p[0]), rel=1e-3)
