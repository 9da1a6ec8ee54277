"""IPOPT's Hessian and Jacobian assembled from blocks are CasADi's own for the whole NLP."""

import numpy as np

from solver.ocp.gait_ocp import GaitOCP, OCPOptions


def _derivatives(ocp: GaitOCP, w: np.ndarray, b: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, ...]:
    s = ocp.nlp_solver("cold")
    g, jac = s.get_function("nlp_jac_g")(w, b)
    hess = s.get_function("nlp_hess_l")(w, b, 0.7, lam)
    return np.asarray(g), jac.full(), hess.full(), np.asarray(s.get_function("nlp_g")(w, b))


def test_block_derivatives_equal_casadis_whole_nlp_ones(patient):
    p = patient.p()
    own = GaitOCP(patient, OCPOptions(compile=False, block_derivatives=False))
    block = GaitOCP(patient, OCPOptions(compile=False, block_derivatives=True))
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
