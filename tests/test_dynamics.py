"""The phase dynamics against biorbd's own RBDL routines and against mechanics."""

import locale

import casadi as ca
import numpy as np
import pytest

from solver.dynamics.multibody import STANCE, build_dynamics, load_biorbd
from solver.model.biomod import biomod
from solver.model.kinematics import joint_points
from solver.problems.gait7 import thesis_patient


@pytest.fixture(scope="module")
def model():
    return thesis_patient()


@pytest.fixture(scope="module")
def dyn(model):
    return build_dynamics(model)


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.normal(0, 0.3, n), 0.8 + rng.normal(0, 0.05, n), rng.normal(0, 0.3, (n, 5))])
    return np.hstack([q, rng.normal(0, 1.5, (n, 7))])


@pytest.mark.parametrize("j", [0, 1])
def test_contact_dynamics_match_rbdl(model, dyn, j):
    """Our Schur-complement KKT solve (4.6) equals ForwardDynamicsConstraintsDirect."""
    m = load_biorbd(biomod(model, STANCE[j]))
    q, qd, tau = ca.MX.sym("q", 7), ca.MX.sym("qd", 7), ca.MX.sym("t", 7)
    ref = ca.Function(
        "ref", [q, qd, tau],
        [m.ForwardDynamicsConstraintsDirect(q, qd, tau).to_mx(),
         m.ContactForcesFromForwardDynamicsConstraintsDirect(q, qd, tau).to_mx(),
         m.ComputeConstraintImpulsesDirect(q, qd).to_mx()],
    )
    from solver.dynamics.torques import generalized_forces

    xs, us, bs = ca.SX.sym("x", 14), ca.SX.sym("u", 4), ca.SX.sym("b", 8)
    tau_f = ca.Function("tau", [xs, us, bs], [generalized_forces(model, xs[:7], xs[7:], us, bs)])
    b = np.array(model.bounds())
    rng = np.random.default_rng(1)
    for x in _random_states(5):
        u = rng.uniform(-1, 1, 4)
        t = np.asarray(tau_f(x, u, b)).ravel()
        qdd, lam, qd_plus = (np.asarray(v).ravel() for v in ref(x[:7], x[7:], t))
        ph = dyn.phases[j]
        assert np.allclose(np.asarray(ph.ode(x, u, b)).ravel()[7:], qdd, rtol=1e-8, atol=1e-7)
        assert np.allclose(np.asarray(ph.ground_reaction(x, u, b)).ravel(), lam, rtol=1e-8, atol=1e-6)
        assert np.allclose(np.asarray(ph.impact(x)).ravel()[7:], qd_plus, rtol=1e-8, atol=1e-8)


def test_ground_reaction_is_force_on_body(model, dyn):
    """λ = M (a_com − g): the ground pushes the walker, so λ_y is support (7.20)."""
    m = load_biorbd(biomod(model, "right"))
    q, qd, qdd = ca.MX.sym("q", 7), ca.MX.sym("qd", 7), ca.MX.sym("a", 7)
    comdd = ca.Function("c", [q, qd, qdd], [m.CoMddot(q, qd, qdd).to_mx()])
    total = sum(s.mass for s in model.segments().values())
    b = np.array(model.bounds())
    for x in _random_states(3, seed=4):
        u = np.array([0.1, -0.2, 0.3, 0.4])
        xd = np.asarray(dyn.phases[0].ode(x, u, b)).ravel()
        a = np.asarray(comdd(x[:7], x[7:], xd[7:])).ravel()
        lam = np.asarray(dyn.phases[0].ground_reaction(x, u, b)).ravel()
        assert np.allclose(lam, [total * a[0], total * (a[1] + 9.81)], rtol=1e-8)


@pytest.mark.parametrize("j", [0, 1])
def test_stance_foot_not_accelerated_and_impact_stops_foot(dyn, model, j):
    """(4.6): G q̈ + Ġ q̇ = 0 in the phase; (4.7): G q̇⁺ = 0 after the impact."""
    b = np.array(model.bounds())
    m = load_biorbd(biomod(model, STANCE[j]))
    q, qd, qdd = ca.MX.sym("q", 7), ca.MX.sym("qd", 7), ca.MX.sym("a", 7)
    acc = ca.Function("acc", [q, qd, qdd], [ca.vertcat(*[a.to_mx() for a in m.rigidContactsAcceleration(q, qd, qdd)])])
    stance_vel = [6, 7] if STANCE[j] == "right" else [4, 5]
    for x in _random_states(3, seed=7 + j):
        xp = np.asarray(dyn.phases[j].impact(x)).ravel()
        assert np.allclose(np.asarray(dyn.feet(xp)).ravel()[stance_vel], 0, atol=1e-10)
        xd = np.asarray(dyn.phases[j].ode(xp, np.array([0.3, -0.1, 0.2, 0.5]), b)).ravel()
        assert np.allclose(np.asarray(acc(xp[:7], xp[7:], xd[7:])).ravel()[:2], 0, atol=1e-7 * np.abs(xd).max())


def test_knee_flexion_puts_foot_behind_knee(dyn):
    q = np.array([0, 0.9, 0, 0.0, 0.5, 0.0, 0.5])
    pts = np.asarray(dyn.bodies(q))
    knee_l, foot_l = pts[:, 1], pts[:, 2]
    assert foot_l[0] < knee_l[0]
    assert np.isclose(np.hypot(*(foot_l - knee_l)), 0.434)
    assert np.isclose(knee_l[1], 0.9 - 0.422)


def test_numpy_kinematics_match_biorbd(model, dyn):
    """The drawing's joint points (numpy) are biorbd's segment origins and foot markers."""
    q = _random_states(6, seed=3)[:, :7]
    ours = joint_points(model, q)
    for k in range(len(q)):
        assert np.allclose(ours[k].T, np.asarray(dyn.bodies(q[k])), atol=1e-12)


def test_passive_reset_forces_716(model, dyn):
    b = np.array(model.bounds())
    x = np.zeros(14)
    x[4], x[6] = b[2] - 0.01, b[7] + 0.02
    pas = np.asarray(dyn.passive(x, b)).ravel()
    assert pas[0] == 0 and pas[2] == 0
    assert np.isclose(pas[1], np.exp(30 * 0.01) - np.exp(30 * (x[4] - b[3])))
    assert np.isclose(pas[3], np.exp(-30 * (x[6] - b[6])) - np.exp(30 * 0.02))


def test_loading_a_model_keeps_the_process_locale(model):
    """biorbd's reader sets the C locale; left so, every later open() without an encoding
    in the worker (and subprocess text in the tests) would be ASCII."""
    before, encoding = locale.setlocale(locale.LC_ALL), locale.getpreferredencoding(False)
    load_biorbd(biomod(model, "right"))
    assert locale.setlocale(locale.LC_ALL) == before
    assert locale.getpreferredencoding(False) == encoding
