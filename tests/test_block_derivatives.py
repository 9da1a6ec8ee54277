"""IPOPT's Hessian and Jacobian assembled from blocks are CasADi's own for the whole NLP."""

import numpy as np
import pytest

from solver.dynamics.multibody import NX
from solver.ocp.gait_ocp import GaitOCP
from solver.ocp.options import OCPOptions


def _derivatives(ocp: GaitOCP, w: np.ndarray, b: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, ...]:
    s = ocp.nlp_solver("cold")
    g, jac = s.get_function("nlp_jac_g")(w, b)
    hess = s.get_function("nlp_hess_l")(w, b, 0.7, lam)
    return np.asarray(g), jac.full(), hess.full(), np.asarray(s.get_function("nlp_g")(w, b))


@pytest.mark.parametrize("landing", [None, 8], ids=["uniform", "finer landing interval"])
def test_block_derivatives_equal_casadis_whole_nlp_ones(patient, landing):
    p = patient.p()
    own = GaitOCP(patient, OCPOptions(compile=False, block_derivatives=False, landing_substeps=landing))
    block = GaitOCP(patient, OCPOptions(compile=False, block_derivatives=True, landing_substeps=landing))
    if landing is not None:  # each phase's landing interval observes the swing foot `landing` times, not 4
        uniform = GaitOCP(patient, OCPOptions(compile=False, landing_substeps=None))
        assert len(block.lbg) == len(uniform.lbg) + 2 * (landing - uniform.options.substeps)
    for name in ("nlp_hess_l", "nlp_jac_g"):
        sp = [o.nlp_solver("cold").get_function(name).sparsity_out(name == "nlp_jac_g") for o in (own, block)]
        # The blocks hold every structural nonzero of CasADi's (the projection onto the contact
        # leaves a few entries CasADi proves zero structurally nonzero in the blocks).
        assert sp[0].is_subset(sp[1]), name
    b = patient.theta_for(p)
    rng = np.random.default_rng(3)
    guess = own.initial_guess(p)
    for w in (guess, guess + 0.01 * rng.normal(size=guess.size)):
        lam = rng.normal(size=len(own.lbg))
        g0, j0, h0, _ = _derivatives(own, w, b, lam)
        g1, j1, h1, g_plain = _derivatives(block, w, b, lam)
        assert np.array_equal(g1, g_plain) and np.array_equal(g1, g0)
        # The Jacobian: the same forward directions per interval, so the same bits.
        assert np.array_equal(j1, j0)
        # The Hessian: the same matrix summed in another order, so equal up to rounding;
        # a missing or misplaced block would differ by the size of its entries.
        assert np.count_nonzero(h0) > 1000
        assert np.max(np.abs(h1 - h0)) <= 1e-12 * np.max(np.abs(h0))
        assert np.allclose(np.tril(h1, -1), 0)


def test_the_classical_ocps_derivatives_are_its_scenarios_blocks(patient):
    """(6.7) takes each scenario's Jacobian and Hessian from the single OCP's blocks, placed at
    that scenario's states and the shared controls; they equal CasADi's of the whole (6.7)."""
    import casadi as ca

    from solver.ocp.classical_gait_ocp import ClassicalGaitOCP

    single = GaitOCP(patient, OCPOptions(compile=False))
    classical = ClassicalGaitOCP(single, 3, shared_initial_state=True)
    d = classical.derivatives(False)
    J, g = classical.nlp(False)
    w, th = classical.w_sym, classical.theta_sym
    lam_f, lam_g = ca.MX.sym("lf"), ca.MX.sym("lg", g.numel())
    ref_jac = ca.Function("j", [w, th], [g, ca.jacobian(g, w)])
    ref_hess = ca.Function("h", [w, th, lam_f, lam_g], [ca.triu(ca.hessian(lam_f * J + ca.dot(lam_g, g), w)[0])])
    rng = np.random.default_rng(5)
    scen = [patient.p(), (0.2, 0.25), (0.3, 0.1)]
    b = np.concatenate([patient.theta_for(p) for p in scen])
    one = single.initial_guess(patient.p())
    w0 = np.zeros(classical.size)
    for s in range(3):
        w0[classical.scenario_indices(s)] = one + 0.01 * rng.normal(size=one.size)
    lam = rng.normal(size=g.numel())
    g0, j0 = (np.asarray(ca.densify(v)) for v in ref_jac(w0, b))
    g1, j1 = (np.asarray(ca.densify(v)) for v in d["jac_g"](w0, b))
    assert g.numel() == len(classical.lbg) and classical.n_shared_rows == 2 * NX
    assert np.array_equal(g1, g0)
    assert np.max(np.abs(j1 - j0)) <= 1e-12 * np.max(np.abs(j0))
    h0 = np.asarray(ca.densify(ref_hess(w0, b, 0.7, lam)))
    h1 = np.asarray(ca.densify(d["hess_lag"](w0, b, 0.7, lam)))
    assert np.count_nonzero(h0) > 3000
    assert np.max(np.abs(h1 - h0)) <= 1e-11 * np.max(np.abs(h0))
    assert np.allclose(np.tril(h1, -1), 0)
