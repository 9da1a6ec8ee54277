"""Flipped Legendre–Gauss–Radau collocation (Section 5.5)."""

import casadi as ca
import numpy as np
import pytest

from solver.transcription.radau import differentiation_matrix, interpolate, radau_points


@pytest.mark.parametrize("d", [1, 2, 3, 4, 5])
def test_points_are_casadis_radau_points(d):
    assert np.allclose(radau_points(d), ca.collocation_points(d, "radau"))
    assert radau_points(d)[-1] == pytest.approx(1.0)


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_differentiation_is_exact_for_polynomials_of_the_degree(d):
    nodes = np.array((0.0, *radau_points(d)))
    D = differentiation_matrix(d)
    for k in range(d + 1):
        assert np.allclose(D @ nodes**k, k * nodes[1:] ** max(k - 1, 0) if k else 0)


def test_interpolation_reproduces_the_polynomial():
    nodes = np.array((0.0, *radau_points(3)))
    vals = np.column_stack([nodes**3 - nodes, 2 * nodes])
    for s in (0.0, 0.3, 0.77, 1.0):
        assert np.allclose(interpolate(3, vals, s), [s**3 - s, 2 * s])
    with pytest.raises(ValueError, match="degree"):
        radau_points(0)
