"""Propositions 5.6–5.10 for the switching indicators, as property tests (Hypothesis)."""

import itertools

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from solver.switched.indicators import PHI, aggregated_jump, phi_inv, phi_omni, phi_subs, relaxation

TOL = 1e-12


@st.composite
def simplex(draw, n):
    w = np.array(draw(st.lists(st.floats(0, 1), min_size=n, max_size=n)))
    if w.sum() == 0:
        w = np.ones(n)
    return w / w.sum()


@st.composite
def vertex(draw, n):
    e = np.zeros(n)
    e[draw(st.integers(0, n - 1))] = 1.0
    return e


@st.composite
def modes(draw, k=2):
    n = draw(st.integers(2, 5))
    return n, [draw(simplex(n)) for _ in range(k)]


@given(modes())
def test_prop_5_6_upper_bounds(data):
    n, (b, c) = data
    assert phi_inv(b, c) <= 1 + TOL and phi_subs(b, c) <= 1 + TOL
    if np.all(b + c <= 1 + 1e-15):
        assert phi_inv(b, c) == pytest.approx(1) and phi_subs(b, c) == pytest.approx(1)
    assert phi_omni(b, c) <= n - 1 + TOL


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_prop_5_6_omni_maximum_is_n_minus_1(n):
    u = np.full(n, 1 / n)
    assert phi_omni(u, u) == pytest.approx(n - 1)  # n(n−1) pairs of min(1/n, 1/n)


@given(modes())
def test_prop_5_7_nonnegative(data):
    _, (b, c) = data
    for phi in PHI.values():
        assert phi(b, c) >= -TOL


@pytest.mark.parametrize("n", [2, 3, 4])
def test_prop_5_7_zero_iff_equal_binary(n):
    eye = np.eye(n)
    for i, j in itertools.product(range(n), range(n)):
        for phi in PHI.values():
            assert (phi(eye[i], eye[j]) == 0) == (i == j)
    rng = np.random.default_rng(0)
    for _ in range(200):
        b = rng.dirichlet(np.ones(n))
        for phi in PHI.values():
            assert phi(b, b) > 0  # fractional modes always cost something


@given(modes(3))
def test_prop_5_8_triangle_inequality_inv_subs(data):
    _, (b, c, d) = data
    for phi in (phi_inv, phi_subs):
        assert phi(b, d) <= phi(b, c) + phi(c, d) + 1e-12


@given(st.integers(2, 5).flatmap(lambda n: st.tuples(vertex(n), simplex(n), vertex(n))))
def test_prop_5_8_triangle_inequality_omni_between_vertices(bcd):
    b, c, d = bcd
    assert phi_omni(b, d) <= phi_omni(b, c) + phi_omni(c, d) + 1e-12


def test_prop_5_8_omni_counterexample():
    """Not in general for omni: b = d = (⅓, ⅓, ⅓) and a vertex c in between (2 > ⅔ + ⅔)."""
    b = d = np.full(3, 1 / 3)
    c = np.array([1.0, 0.0, 0.0])
    assert phi_omni(b, d) == pytest.approx(2.0)
    assert phi_omni(b, c) + phi_omni(c, d) == pytest.approx(4 / 3)


@given(st.integers(2, 5).flatmap(lambda n: st.tuples(st.just(n), st.integers(0, n - 1), st.integers(0, n - 1),
                                                      simplex(n))))
def test_prop_5_9_equality_iff_mass_on_the_two_modes(data):
    n, m, k, c = data
    if m == k:
        return
    b, d = np.eye(n)[m], np.eye(n)[k]
    for phi in PHI.values():
        equal = abs(phi(b, d) - (phi(b, c) + phi(c, d))) <= 1e-9
        assert equal == (abs(c[m] + c[k] - 1) <= 1e-9), (phi.__name__, c)


@given(st.tuples(simplex(2), simplex(2)))
def test_prop_5_10_all_equal_for_two_modes(bc):
    b, c = bc
    assert phi_omni(b, c) == pytest.approx(phi_inv(b, c), abs=1e-12)
    assert phi_inv(b, c) == pytest.approx(phi_subs(b, c), abs=1e-12)


@pytest.mark.parametrize("kind", ["omniscient", "involved", "subsequent"])
def test_relaxation_minimum_is_phi(kind):
    """min over θ, β ∈ [0, 1] of the relaxed cost subject to (5.10)/(5.12)/(5.14) equals φ."""
    n = 3
    rng = np.random.default_rng(2)
    a0, a1 = ca.MX.sym("a0", n), ca.MX.sym("a1", n)
    r = relaxation(kind, n, a0, a1)
    w = ca.vertcat(r.theta, r.beta)
    solver = ca.nlpsol("s", "ipopt", {"x": w, "p": ca.vertcat(a0, a1), "f": r.cost, "g": r.g},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-10})
    for _ in range(5):
        b, c = rng.dirichlet(np.ones(n)), rng.dirichlet(np.ones(n))
        res = solver(x0=0.5, p=np.concatenate([b, c]), lbx=0, ubx=1, lbg=0, ubg=np.inf)
        assert float(res["f"]) == pytest.approx(PHI[kind](b, c), abs=1e-6)


@pytest.mark.parametrize("kind", ["omniscient", "involved", "subsequent"])
def test_upper_bounds_pin_theta_to_the_indicator(kind):
    """With θ ≤ both arguments of its min as well, even the largest feasible cost is φ; without
    them θ can grow to its bound 1 (the partial jumps without a switch that Section 5.7 warns of)."""
    n = 3
    rng = np.random.default_rng(3)
    a0, a1 = ca.MX.sym("a0", n), ca.MX.sym("a1", n)
    r = relaxation(kind, n, a0, a1)
    w = ca.vertcat(r.theta, r.beta)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-10}
    pinned = ca.nlpsol("s", "ipopt", {"x": w, "p": ca.vertcat(a0, a1), "f": -r.cost, "g": ca.vertcat(r.g, r.upper)},
                       opts)
    loose = ca.nlpsol("l", "ipopt", {"x": w, "p": ca.vertcat(a0, a1), "f": -r.cost, "g": r.g}, opts)
    for _ in range(5):
        b, c = rng.dirichlet(np.ones(n)), rng.dirichlet(np.ones(n))
        args = {"x0": 0.5, "p": np.concatenate([b, c]), "lbx": 0, "ubx": 1, "lbg": 0, "ubg": np.inf}
        assert -float(pinned(**args)["f"]) == pytest.approx(PHI[kind](b, c), abs=1e-6)
        assert -float(loose(**args)["f"]) > PHI[kind](b, c) + 0.1


def test_aggregated_jumps_reduce_to_the_single_jump_for_binary_switches():
    x = np.array([1.0, 2.0])
    jumps = {(0, 1): lambda v: v + 10, (1, 0): lambda v: v - 10}
    z = np.array([1.0, 0.0])
    assert np.allclose(aggregated_jump("omniscient", 2, jumps, x, z), x + 10)
    assert np.allclose(aggregated_jump("omniscient", 2, jumps, x, np.zeros(2)), x)
    sym = {(0, 1): lambda v: -v}
    assert np.allclose(aggregated_jump("involved", 2, sym, x, np.array([1.0, 1.0])), -x)
    after = {0: lambda v: v * 0, 1: lambda v: v * 3}
    assert np.allclose(aggregated_jump("subsequent", 2, after, x, np.array([0.0, 1.0])), 3 * x)
    with pytest.raises(ValueError, match="jumps"):
        aggregated_jump("omniscient", 2, {(0, 1): lambda v: v}, x, z)


def test_bad_input():
    with pytest.raises(ValueError, match="modes"):
        phi_omni([1.0], [1.0])
    with pytest.raises(ValueError, match="conv"):
        phi_inv([0.7, 0.7], [0.5, 0.5])
    with pytest.raises(ValueError, match="indicators"):
        relaxation("clairvoyant", 2, ca.MX.sym("a", 2), ca.MX.sym("b", 2))
    with pytest.raises(ValueError, match="at least two modes"):
        relaxation("involved", 1, ca.MX.sym("a", 1), ca.MX.sym("b", 1))


settings.register_profile("ci", deadline=None, max_examples=200)
settings.load_profile("ci")
