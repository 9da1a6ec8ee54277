"""The switched OCP of Chapter 5 on the simplest walker (7.13): Section 7.1.6 and its physics."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from solver.problems.multistage_walker import solve_multistage
from solver.problems.switched_walker import (
    EPS_C,
    EPS_P,
    T_F_THESIS,
    WALKER_OPTIONS,
    switched_walker,
    walker_problem,
    walking_guess,
)
from solver.switched.homotopy import planned_iterations
from solver.switched.nlp import SwitchedNLP, initial_indicators
from solver.switched.problem import HomotopyOptions


def test_bad_input_names_the_field():
    prob = walker_problem()
    with pytest.raises(ValueError, match="n_modes"):
        dataclasses.replace(prob, n_modes=1, dynamics=prob.dynamics[:1], mode_constraints=prob.mode_constraints[:1])
    with pytest.raises(ValueError, match=r"jumps\[\(0, 1\)\]"):
        dataclasses.replace(prob, jumps={(0, 1): lambda x: x[:3], (1, 0): lambda x: x})
    with pytest.raises(ValueError, match="dynamics"):
        dataclasses.replace(prob, dynamics=prob.dynamics[:1])
    for field, value in (("gamma0", 0.0), ("gamma0", -1e-3), ("rho", 0.0), ("rho", 1.0), ("rho", 1.5),
                         ("gamma_acc", 1.0), ("degree", 0)):
        with pytest.raises(ValueError, match=field):
            HomotopyOptions(**{field: value})
    with pytest.raises(ValueError, match="indicators"):
        walker_problem("clairvoyant")
    assert prob.n_modes == len(prob.dynamics) == len(prob.mode_constraints) == 2
    assert set(prob.jumps) == {(0, 1), (1, 0)}


def test_the_thesis_homotopy_has_ten_iterations():
    assert planned_iterations(HomotopyOptions()) == 10  # γ₀ ρ⁹ = 9.8e-6 ≤ γ_acc = 1e-5 (Section 7.1.6)


@pytest.mark.parametrize("upper", [False, True])
def test_block_derivatives_are_casadis(upper):
    """The assembled Jacobian and Lagrangian Hessian equal CasADi's own on a random point."""
    opts = HomotopyOptions(theta_upper_bounds=upper)
    nlp = SwitchedNLP(walker_problem(), np.array([0.2, 0.3, 0.1, 0.4]), opts)
    w, g, f = nlp.nlp["x"], nlp.nlp["g"], nlp.nlp["f"]
    p = nlp.nlp["p"]
    lam_f, lam_g = ca.MX.sym("lf"), ca.MX.sym("lg", g.numel())
    ref_j = ca.Function("j", [w, p], [ca.jacobian(g, w)])
    ref_h = ca.Function("h", [w, p, lam_f, lam_g], [ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), w)[0])])
    rng = np.random.default_rng(1)
    x, lf, lg = rng.uniform(0.1, 0.9, w.numel()), 0.7, rng.normal(size=g.numel())
    _, jac = nlp.derivatives["jac_g"](x, 1e-3)
    hess = nlp.derivatives["hess_lag"](x, 1e-3, lf, lg)
    assert np.allclose(np.asarray(ca.densify(jac)), np.asarray(ca.densify(ref_j(x, 1e-3))), atol=1e-10)
    assert np.allclose(np.asarray(ca.densify(hess)), np.asarray(ca.densify(ref_h(x, 1e-3, lf, lg))), atol=1e-9)


def test_integrality_penalty_5_23():
    """π₂ Σ_j ∫ α_j (1 − α_j) dt, in transformed time Σ_i h_i T_i Σ_j a_ij (1 − a_ij)."""
    h = np.array([0.2, 0.3, 0.1, 0.4])
    plain = SwitchedNLP(walker_problem(), h, HomotopyOptions())
    pen = SwitchedNLP(walker_problem(), h, HomotopyOptions(integrality_penalty=2.0))
    f0 = ca.Function("f0", [plain.nlp["x"], plain.nlp["p"]], [plain.nlp["f"]])
    f1 = ca.Function("f1", [pen.nlp["x"], pen.nlp["p"]], [pen.nlp["f"]])
    w = np.random.default_rng(4).uniform(0.1, 0.9, plain.lbw.size)
    s, _, _ = plain.unpack(w)
    T = w[-len(h):]
    expected = 2.0 * float(np.sum(h * T * np.sum(s.A * (1 - s.A), axis=1)))
    assert float(f1(w, 1e-3) - f0(w, 1e-3)) == pytest.approx(expected, rel=1e-12)
    assert expected > 0


def test_warm_start_indicators_are_the_min():
    """Section 7.1.5: θ^i = min(α_j1(t_i), α_j2(t_{i+1})), so the relaxation holds with equality."""
    g = walking_guess()
    th, be = initial_indicators(walker_problem(), g.A, 2)
    switches = np.flatnonzero(np.argmax(g.A[1:], 1) != np.argmax(g.A[:-1], 1))
    assert len(switches) == 3
    assert np.all(th.sum(axis=1)[switches] == 1) and th.sum() == 3
    assert set(np.unique(be)) <= {0.0, 1.0}


def test_two_iterations_refine_the_grid_and_keep_the_modes_binary():
    res = switched_walker(opts=dataclasses.replace(WALKER_OPTIONS, gamma_acc=2.6e-3))
    assert res.status == "success", res.reason
    assert [i["gamma"] for i in res.iterations] == [5e-3, 2.5e-3]
    assert res.iterations[1]["intervals"] > res.iterations[0]["intervals"] == 20  # (7.14) bisected some
    assert res.iterations[1]["nlp_variables"] > res.iterations[0]["nlp_variables"]
    assert res.mode_sequence == [1, 2, 1, 2]
    assert res.max_fractional_alpha < 1e-3 and res.max_fractional_theta < 1e-3
    assert res.checks["x_h_end_m"] >= 1.8 - 1e-6


def test_the_thesis_relaxation_alone_ends_fractional_and_says_so():
    """Without θ's upper bounds the NLP buys a partial impact with no switch (θ ≈ 0.4): the result is
    "fractional" with the measured deviation, not a success."""
    opts = dataclasses.replace(WALKER_OPTIONS, theta_upper_bounds=False, gamma_acc=2.6e-3)
    res = switched_walker(opts=opts)
    assert res.status == "fractional"
    assert res.max_fractional_theta > 0.1
    assert f"{res.max_fractional_theta:.2e}" in res.reason


@pytest.fixture(scope="module")
def walk():
    return switched_walker()


@pytest.mark.slow
def test_section_7_1_6_homotopy(walk):
    res = walk
    assert res.status == "success", res.reason
    assert len(res.iterations) == 10 and res.iterations[-1]["gamma"] <= 1e-5  # "in the 10th iteration"
    assert all(i["status"] == "Solve_Succeeded" for i in res.iterations)
    assert res.max_fractional_alpha < 1e-3 and res.max_fractional_theta < 1e-3  # Fig. 7.5
    assert res.mode_sequence == [1, 2, 1, 2] and res.switches == 3
    assert abs(res.t_f - T_F_THESIS) / T_F_THESIS < 0.1  # ours 5.19 s against ≈ 5.436 s
    sizes = [i["nlp_variables"] for i in res.iterations]
    assert sizes == sorted(sizes) and sizes[-1] > 10 * sizes[0]


@pytest.mark.slow
def test_section_7_1_6_walker_walks(walk):
    c = walk.checks
    assert c["x_h_end_m"] >= 1.8 - 1e-6  # (7.4)
    assert c["cyclicity_max_abs"] <= EPS_C + 1e-6  # (7.5)
    assert c["min_foot_height_m"] >= -EPS_P - 1e-3  # (7.6) at every collocation point, not only the grid
    assert c["min_head_height_m"] >= 0.8 - 1e-3
    assert c["stance_foot_max_abs"] < 1e-3  # (7.7)/(7.8) as |a c| ≤ γ at the grid points
    assert c["jump_without_switch_max_abs"] < 1e-4 and c["theta_without_switch_max"] < 1e-3
    assert c["impact_energy_change_max_J"] < 0  # every switch is an inelastic impact (4.7)


@pytest.mark.slow
def test_subsequent_indicators_coincide_with_omniscient_for_two_modes():
    """Section 7.1.5: for two modes both sets of indicators coincide."""
    opts = dataclasses.replace(WALKER_OPTIONS, gamma_acc=1.2e-3)
    omni, subs = switched_walker("omniscient", opts), switched_walker("subsequent", opts)
    assert omni.status == subs.status == "success"
    assert subs.mode_sequence == omni.mode_sequence
    assert subs.t_f == pytest.approx(omni.t_f, rel=1e-4)
    assert subs.objective == pytest.approx(omni.objective, rel=1e-4)


def _walks(r, eps_c=EPS_C):
    assert r.status == "success", r.reason
    assert r.min_foot_height_m >= -EPS_P - 1e-6  # (7.6) at every collocation node
    assert r.cyclicity_max_abs <= eps_c + 1e-6


def test_fixed_order_multistage_walker_walks():
    r = solve_multistage("fixed_order", steps=4)
    _walks(r)
    assert r.x_h_end_m >= 1.8 - 1e-6 and r.mode_sequence == [1, 2, 1, 2]
    assert len(r.phase_durations) == 4 and min(r.phase_durations) > 0.5
    assert r.objective == pytest.approx(r.effort + r.t_f + 3)  # (7.9) with |S| = 3


@pytest.mark.slow
def test_appendix_a2_gait_cycle():
    r = solve_multistage("appendix_a2", weight=0.5)
    _walks(r, eps_c=1e-6)  # (A.11), (A.12) hold exactly
    assert r.steps == 2 and r.x_h_end_m >= 1.0 - 1e-6  # x_end = l
    assert r.objective == pytest.approx(0.5 * r.t_f + 0.5 * r.effort)  # (A.13)


@pytest.mark.slow
def test_switched_and_fixed_order_agree_on_the_same_walk(walk):
    """The free sequence found the fixed order's four steps; with the switch times free in the
    multi-stage model (not on grid points) its objective is at most slightly lower."""
    fixed = solve_multistage("fixed_order", steps=len(walk.mode_sequence))
    assert fixed.mode_sequence == walk.mode_sequence
    assert fixed.objective <= walk.objective + 1e-3
    assert walk.objective == pytest.approx(fixed.objective, rel=0.02)
    assert walk.t_f == pytest.approx(fixed.t_f, rel=0.02)


def test_one_problem_with_two_penalties_keeps_both_hessians_right():
    """The blocks are cached per problem; π₂ weights their Hessian, so it must be part of the key."""
    prob, h = walker_problem(), np.array([0.2, 0.3, 0.1, 0.4])
    SwitchedNLP(prob, h, HomotopyOptions())
    nlp = SwitchedNLP(prob, h, HomotopyOptions(integrality_penalty=2.0))
    w = np.random.default_rng(1).uniform(0.1, 0.9, nlp.lbw.size)
    lg = np.random.default_rng(2).normal(size=nlp.lbg.size)
    x, f, g = nlp.nlp["x"], nlp.nlp["f"], nlp.nlp["g"]
    ref = ca.Function("h", [x, nlp.nlp["p"]], [ca.triu(ca.hessian(f + ca.dot(lg, g), x)[0])])(w, 1e-3)
    ours = nlp.derivatives["hess_lag"](w, 1e-3, 1.0, lg)
    assert np.allclose(np.asarray(ca.densify(ours)), np.asarray(ca.densify(ref)), atol=1e-9)
