"""The simplest walker's dynamics (Appendix A.1) against the thesis's own closed forms and physics."""

import math

import casadi as ca
import numpy as np
import pytest

from solver.problems.simplest_walker import NQ, WalkerParameters, build, kkt

P = WalkerParameters(M=1.0, m=0.1, leg=1.0)
DYN = build(P)
rng = np.random.default_rng(0)


def test_kinetic_energy_is_the_printed_one():
    for _ in range(20):
        q, qd = rng.normal(size=NQ), rng.normal(size=NQ)
        M, m, L = P.M, P.m, P.leg
        T = ((M + 2 * m) / 2 * (qd[0] ** 2 + qd[1] ** 2) + 0.5 * m * L**2 * (qd[2] ** 2 + qd[3] ** 2)
             + m * L * qd[2] * (-qd[0] * math.cos(q[2]) + qd[1] * math.sin(q[2]))
             + m * L * qd[3] * (-qd[0] * math.cos(q[3]) + qd[1] * math.sin(q[3])))
        U = (M + 2 * m) * P.g * q[1] - m * P.g * L * (math.cos(q[2]) + math.cos(q[3]))
        assert float(DYN.energy(np.concatenate([q, qd]))) == pytest.approx(T + U, rel=1e-12)


def test_kkt_inverse_matches_appendix_a1():
    qs = ca.SX.sym("q", NQ)
    K = ca.Function("K", [qs], [kkt(1, qs, P)])
    for _ in range(10):
        q = rng.uniform(-1, 1, NQ)
        inv = np.linalg.inv(np.asarray(K(q)))
        fl, fr = q[2], q[3]
        d = P.M + P.m * math.sin(fr - fl) ** 2
        assert inv[0, 0] == pytest.approx(math.cos(fl) ** 2 / d)
        assert inv[0, 1] == pytest.approx(-math.sin(2 * fl) / (2 * d))
        assert inv[0, 2] == pytest.approx(math.cos(fl) / (P.leg * d))
        assert inv[0, 3] == pytest.approx(math.cos(fl) * math.cos(fr - fl) / (P.leg * d))
        assert inv[1, 1] == pytest.approx(math.sin(fl) ** 2 / d)
        assert inv[1, 2] == pytest.approx(-math.sin(fl) / (P.leg * d))


def stance_state(phi_l, phi_r, dphi_l, dphi_r):
    """Left foot at the origin, at rest: the head follows from φ_l and φ̇_l."""
    xh, yh = P.leg * math.sin(phi_l), P.leg * math.cos(phi_l)
    dxh, dyh = P.leg * math.cos(phi_l) * dphi_l, -P.leg * math.sin(phi_l) * dphi_l
    return np.array([xh, yh, phi_l, phi_r, dxh, dyh, dphi_l, dphi_r])


def rk4(f, x, h, n):
    for _ in range(n):
        k1 = np.asarray(f(x, [0, 0])).ravel()
        k2 = np.asarray(f(x + h / 2 * k1, [0, 0])).ravel()
        k3 = np.asarray(f(x + h / 2 * k2, [0, 0])).ravel()
        k4 = np.asarray(f(x + h * k3, [0, 0])).ravel()
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_passive_motion_keeps_energy_and_the_contact():
    x0 = stance_state(-0.2, 0.3, 0.8, -0.5)
    x1 = rk4(DYN.ode[0], x0, 1e-3, 400)
    assert float(DYN.energy(x1)) == pytest.approx(float(DYN.energy(x0)), abs=1e-8)
    feet = np.asarray(DYN.feet(x1)).ravel()
    assert abs(feet[0]) < 1e-8 and abs(feet[1]) < 1e-8
    lam = float(np.asarray(DYN.force[0](x0, [0, 0])).ravel()[1])
    assert lam > 0  # the ground pushes up on the stance foot


def test_impact_stops_the_new_stance_foot_and_loses_energy():
    x = stance_state(-0.2, 0.2, 1.0, -1.5)
    xp = np.asarray(DYN.impact[1](x)).ravel()
    assert np.allclose(xp[:NQ], x[:NQ])
    G = np.array([[1, 0, 0, -P.leg * math.cos(x[3])], [0, 1, 0, P.leg * math.sin(x[3])]])
    assert np.allclose(G @ xp[NQ:], 0, atol=1e-12)
    assert float(DYN.energy(xp)) < float(DYN.energy(x))


@pytest.mark.parametrize("field", ["M", "m", "leg"])
def test_bad_parameters(field):
    with pytest.raises(ValueError, match=field):
        WalkerParameters(**{field: -1.0})
