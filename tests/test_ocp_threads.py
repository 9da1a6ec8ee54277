"""The interval maps on threads compute the same NLP, to the last bit, as serially."""

import numpy as np
import pytest

from solver.ocp.gait_ocp import GaitOCP
from solver.ocp.options import OCPOptions


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2"])
def test_threads_must_be_a_positive_integer(bad):
    with pytest.raises(ValueError, match="threads"):
        OCPOptions(threads=bad)


def test_threaded_hessian_and_jacobian_equal_the_serial_ones(patient):
    p = patient.p()
    built = {n: GaitOCP(patient, OCPOptions(compile=False, threads=n)) for n in (1, 2)}
    w = built[1].initial_guess(p)
    b = patient.theta_for(p)
    lam = np.random.default_rng(0).normal(size=len(built[1].lbg))
    out = {}
    for n, ocp in built.items():
        s = ocp.nlp_solver("cold")
        out[n] = [
            np.asarray(s.get_function("nlp_g")(w, b)),
            s.get_function("nlp_jac_g")(w, b)[1].full(),
            s.get_function("nlp_hess_l")(w, b, 1.0, lam).full(),
        ]
    for serial, threaded in zip(out[1], out[2], strict=True):
        assert np.array_equal(serial, threaded)
    assert np.count_nonzero(out[2][2]) > 1000
    # So a solution found with either warm-starts the other (the service's cache), while each
    # keeps its own compiled solver.
    assert built[1].solution_family == built[2].solution_family
    assert built[1].family != built[2].family
