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


@given(n=st.integers(0, 60), parts=st.integers(1, 7), schedule=st.lists(st.integers(0, 6), max_size=200),
       held=st.dictionaries(st.integers(0, 59), st.integers(0, 6), max_size=20))
@settings(max_examples=400, deadline=None)
def test_claiming_parts_cover_the_grid_once_at_any_speeds(n, parts, schedule, held):
    """``schedule`` says which part moves next (the rest run to the end in turn); ``held`` are
    points a part claimed in an earlier delivery, under any walk. Every point is solved, once,
    and by the part that holds it."""
    owner = {i: k % parts for i, k in held.items() if i < n}
    before = dict(owner)

    def claim_for(k: int):
        def claim(i: int) -> bool:
            if i in owner:
                return owner[i] == k
            owner[i] = k
            return True
        return claim

    walks = [walk(n, k, parts, claim_for(k)) for k in range(parts)]
    solved: list[tuple[int, int]] = []

    def step(k: int) -> bool:
        i = next(walks[k], None)
        if i is not None:
            solved.append((i, k))
        return i is not None

    for k in schedule:
        step(k % parts)
    for k in range(parts):
        while step(k):
            pass
    assert sorted(i for i, _ in solved) == list(range(n))
    assert all(owner[i] == k for i, k in solved) and all(owner[i] == k for i, k in before.items())


def test_each_part_walks_its_segment_forward_then_the_others():
    def alone(n, k, parts, taken=()):
        return list(walk(n, k, parts, lambda i: i not in taken))

    assert alone(10, 0, 1) == list(range(10))
    # One worker for two parts: the first walks the whole grid forward, as one part would.
    assert alone(10, 0, 2) == list(range(10))
    # The other part began: its segment is taken from the end.
    assert alone(10, 0, 2, taken={5, 6}) == [0, 1, 2, 3, 4, 9, 8, 7]
    assert alone(10, 1, 2, taken={0}) == [5, 6, 7, 8, 9, 4, 3, 2, 1]
    assert alone(9, 1, 3, taken={6, 0}) == [3, 4, 5, 8, 7, 2, 1]
    # Points left by an earlier walk's parts are swept up at the end.
    assert alone(9, 0, 2, taken={4, 8}) == [0, 1, 2, 3, 5, 6, 7]
    assert alone(9, 1, 2, taken={4, 0, 1, 2}) == [3, 5, 6, 7, 8]
    with pytest.raises(ValueError, match="parts"):
        list(walk(9, 3, 3))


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
                return owner[i] == k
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
    got = sorted((q for r in results.values() for q in r.points), key=lambda q: q["index"])
    assert [q["index"] for q in got] == list(range(n))
    assert {len(results[0].points), len(results[1].points)} == {4, 5}
    assert [q["index"] for q in results[0].points][:4] == [0, 1, 2, 3]  # each its own half first
    assert [q["index"] for q in results[1].points][:4] == [4, 5, 6, 7]
    for q, r in zip(got, one.points, strict=True):
        assert q["p"] == r["p"] and q["status"] == "success"
        assert q["value"] == pytest.approx(r["value"], rel=1e-6)
        assert q["value"] == pytest.approx(t_nominal(q["p"][0]), rel=1e-3)


def test_a_cancel_stops_the_sweep_and_claims_nothing_more():
    car = RocketCar(16)
    box, claimed = Box((2.0,), (4.0,)), []
    done: list[int] = []

    def claim(i: int) -> bool:
        claimed.append(i)
        return True

    cut = sweep(SolvedPoints(car, [car.solve(3.0)], 0.5), OBJECTIVE, box, 5, part=(0, 2), claim=claim,
                cancelled=lambda: len(done) >= 2, on_point=lambda q: done.append(q["index"]))
    assert cut.status == "cancelled" and [q["index"] for q in cut.points] == [0, 1] and claimed == [0, 1]
    # A cancel that comes after the last point leaves the finished sweep as it is.
    whole = sweep(SolvedPoints(car, [car.solve(3.0)], 0.5), OBJECTIVE, box, 5,
                  cancelled=lambda: len(done) >= 7, on_point=lambda q: done.append(q["index"]))
    assert whole.status == "success" and len(whole.points) == 5
