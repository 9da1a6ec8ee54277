"""The classical robust counterpart (6.7) of the gait OCP beside the Training Approach (Prop. 6.2)."""

import pytest

from solver.bilevel.box import Box
from solver.ocp.classical_gait_ocp import ClassicalGaitOCP

from .service_helpers import rad

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def classical_ocp(ocp):
    """The four-scenario NLP, built (and compiled into the cache) before anything is solved; it
    reuses the single OCP's compiled block derivatives (conftest.FILE_ORDER)."""
    return ClassicalGaitOCP(ocp, 4)


def test_classical_is_never_better_than_training(classical_ocp, ocp, preop):
    from solver.bilevel.classical import classical

    # Near p_pre the classical NLP (6.7) converges from the Training solution (71 iterations);
    # around p = 10° it did once in 203 iterations and failed in other runs (README, fidelity).
    out = classical(ocp, Box(rad(19, 19), rad(20, 20)), rad(19.5, 19.5), preop=preop)
    assert out["status"] == "success", out["reason"]
    assert out["training"]["p_worst_deg"] == pytest.approx([20.0, 20.0], abs=0.05)
    assert out["feasible"] and out["gap_to_training"] > 0.01 and out["prop_6_2_holds"]
    assert out["phi_classical"] == pytest.approx(out["phi_training_worst"] + out["gap_to_training"])
