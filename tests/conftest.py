import math

import pytest

from solver.ocp.gait_ocp import GaitOCP
from solver.problems.gait7 import thesis_patient


@pytest.fixture(scope="session")
def patient():
    return thesis_patient()


@pytest.fixture(scope="session")
def ocp(patient):
    return GaitOCP(patient)


@pytest.fixture(scope="session")
def preop(ocp):
    from solver.homotopy.patient_gait import solve_preop

    sol = solve_preop(ocp)
    assert sol.success, sol.reason
    return sol


def rad(*deg):
    return tuple(math.radians(d) for d in deg)
