"""The phase dynamics in θ against biorbd's own RBDL routines, at random patients, and against mechanics."""

import locale

import casadi as ca
import numpy as np
import pytest

from solver.dynamics.mirror import THETA_MIRROR, U_MIRROR, X_MIRROR, is_symmetric, mirrored
from solver.dynamics.multibody import STANCE, Topology, biorbd_dynamics, build_dynamics, load_biorbd
from solver.dynamics.planar_chain import foot_kinematics
from solver.dynamics.torques import generalized_forces
from solver.model.biomod import biomod
from solver.model.kinematics import joint_points
from solver.model.patient import PatientModel
from solver.problems.gait7 import thesis_patient


@pytest.fixture(scope="module")
def model():
    return thesis_patient()


@pytest.fixture(scope="module")
def dyn(model):
    return build_dynamics(Topology.of(model))


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.normal(0, 0.3, n), 0.8 + rng.normal(0, 0.05, n), rng.normal(0, 0.3, (n, 5))])
    return np.hstack([q, rng.normal(0, 1.5, (n, 7))])


def random_patient(seed: int) -> PatientModel:
    """A patient nobody has seen: masses, lengths, centres of mass and inertias drawn
    independently per segment and side (asymmetric), and the joints' constants too."""
    rng = np.random.default_rng(seed)
    m = thesis_patient().scaled(mass=rng.uniform(0.3, 1.4), length=rng.uniform(0.55, 1.15))
    values = {}
    for seg in ("upper_body", "thigh_left", "shank_left", "thigh_right", "shank_right"):
        values[f"{seg}_mass"] = m.value(f"{seg}_mass") * rng.uniform(0.8, 1.2)
        values[f"{seg}_inertia"] = m.value(f"{seg}_inertia") * rng.uniform(0.7, 1.3)
        values[f"{seg}_com_x"] = rng.normal(0, 0.02)
        values[f"{seg}_com_y"] = m.value(f"{seg}_com_y") * rng.uniform(0.85, 1.15)
        if seg != "upper_body":
            values[f"{seg}_length"] = m.value(f"{seg}_length") * rng.uniform(0.9, 1.1)
    for j in ("hip_left", "knee_left", "hip_right", "knee_right"):
        values[f"{j}_tau_max"] = rng.uniform(20, 150)
        values[f"{j}_damping"] = rng.uniform(0, 0.1)
    return m.with_values(values)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("j", [0, 1])
def test_contact_dynamics_match_rbdl_at_random_patients(dyn, seed, j):
    """Our chain in θ with its Schur-complement KKT solve (4.6) equals RBDL's
    ForwardDynamicsConstraintsDirect, its contact forces and its impulses (4.7), for patients
    whose numbers are only values of θ (one graph for all of them)."""
    model = random_patient(seed)
    m = load_biorbd(biomod(model, STANCE[j]))
    q, qd, tau = ca.MX.sym("q", 7), ca.MX.sym("qd", 7), ca.MX.sym("t", 7)
    ref = ca.Function(
        "ref", [q, qd, tau],
        [m.ForwardDynamicsConstraintsDirect(q, qd, tau).to_mx(),
         m.ContactForcesFromForwardDynamicsConstraintsDirect(q, qd, tau).to_mx(),
         m.ComputeConstraintImpulsesDirect(q, qd).to_mx()],
    )
    xs, us, ts = ca.SX.sym("x", 14), ca.SX.sym("u", 4), ca.SX.sym("theta", len(model.theta()))
    tau_f = ca.Function("tau", [xs, us, ts], [generalized_forces(Topology.of(model).passive, xs[:7], xs[7:], us, ts)])
    theta = model.theta()
    rng = np.random.default_rng(seed + 10)
    for x in _random_states(5, seed):
        u = rng.uniform(-1, 1, 4)
        t = np.asarray(tau_f(x, u, theta)).ravel()
        qdd, lam, qd_plus = (np.asarray(v).ravel() for v in ref(x[:7], x[7:], t))
        ph = dyn.phases[j]
        assert np.allclose(np.asarray(ph.ode(x, u, theta)).ravel()[7:], qdd, rtol=1e-8, atol=1e-7)
        assert np.allclose(np.asarray(ph.ground_reaction(x, u, theta)).ravel(), lam, rtol=1e-8, atol=1e-6)
        assert np.allclose(np.asarray(ph.impact(x, theta)).ravel()[7:], qd_plus, rtol=1e-8, atol=1e-8)
    # The foot points and the drawing's joint points are biorbd's markers and segment origins.
    rbdl = biorbd_dynamics(model)
    for x in _random_states(3, seed + 5):
        assert np.allclose(np.asarray(dyn.feet(x, theta)), np.asarray(rbdl.feet(x, theta)), atol=1e-12)
        assert np.allclose(np.asarray(dyn.bodies(x[:7], theta)), np.asarray(rbdl.bodies(x[:7], theta)), atol=1e-12)
        assert np.allclose(joint_points(model, x[:7]).T, np.asarray(dyn.bodies(x[:7], theta)), atol=1e-12)


def test_ground_reaction_is_force_on_body(model, dyn):
    """λ = M (a_com − g): the ground pushes the walker, so λ_y is support (7.20)."""
    model = random_patient(7)
    m = load_biorbd(biomod(model, "right"))
    q, qd, qdd = ca.MX.sym("q", 7), ca.MX.sym("qd", 7), ca.MX.sym("a", 7)
    comdd = ca.Function("c", [q, qd, qdd], [m.CoMddot(q, qd, qdd).to_mx()])
    total = sum(s.mass for s in model.segments().values())
    theta = model.theta()
    for x in _random_states(3, seed=4):
        u = np.array([0.1, -0.2, 0.3, 0.4])
        xd = np.asarray(dyn.phases[0].ode(x, u, theta)).ravel()
        a = np.asarray(comdd(x[:7], x[7:], xd[7:])).ravel()
        lam = np.asarray(dyn.phases[0].ground_reaction(x, u, theta)).ravel()
        assert np.allclose(lam, [total * a[0], total * (a[1] + 9.81)], rtol=1e-8)


@pytest.mark.parametrize("j", [0, 1])
def test_stance_foot_not_accelerated_and_impact_stops_foot(dyn, model, j):
    """(4.6): G q̈ + Ġ q̇ = 0 in the phase; (4.7): G q̇⁺ = 0 after the impact."""
    theta = model.theta()
    m = load_biorbd(biomod(model, STANCE[j]))
    q, qd, qdd = ca.MX.sym("q", 7), ca.MX.sym("qd", 7), ca.MX.sym("a", 7)
    acc = ca.Function("acc", [q, qd, qdd], [ca.vertcat(*[a.to_mx() for a in m.rigidContactsAcceleration(q, qd, qdd)])])
    stance_vel = [6, 7] if STANCE[j] == "right" else [4, 5]
    for x in _random_states(3, seed=7 + j):
        xp = np.asarray(dyn.phases[j].impact(x, theta)).ravel()
        assert np.allclose(np.asarray(dyn.feet(xp, theta)).ravel()[stance_vel], 0, atol=1e-10)
        xd = np.asarray(dyn.phases[j].ode(xp, np.array([0.3, -0.1, 0.2, 0.5]), theta)).ravel()
        assert np.allclose(np.asarray(acc(xp[:7], xp[7:], xd[7:])).ravel()[:2], 0, atol=1e-7 * np.abs(xd).max())


def test_baumgarte_pulls_a_sinking_foot_back(model):
    """With α > 0 the stance foot's acceleration is −2α ẏ − α² y (vertical) and −2α ẋ
    (horizontal) instead of 0: on the ground and at rest the dynamics are (4.6) unchanged,
    and a foot that has drifted is pulled back."""
    alpha = 20.0
    plain, stab = build_dynamics(Topology.of(model)), build_dynamics(Topology.of(model), alpha)
    theta = model.theta()
    ts, q, qd, a = ca.SX.sym("t", len(theta)), ca.SX.sym("q", 7), ca.SX.sym("qd", 7), ca.SX.sym("a", 7)
    p, G, dG = foot_kinematics(ts, q, qd, "right")
    foot = ca.Function("foot", [q, qd, a, ts], [p, G @ qd, G @ a + dG])
    u = np.array([0.2, -0.1, 0.3, 0.1])
    for x in _random_states(4, seed=11):
        a0 = np.asarray(plain.phases[0].ode(x, u, theta)).ravel()[7:]
        a1 = np.asarray(stab.phases[0].ode(x, u, theta)).ravel()[7:]
        pos, vel, acc0 = (np.asarray(v).ravel() for v in foot(x[:7], x[7:], a0, theta))
        acc1 = np.asarray(foot(x[:7], x[7:], a1, theta)[2]).ravel()
        tol = 1e-7 * np.abs(a0).max()
        assert np.allclose(acc0, 0, atol=tol)
        assert np.allclose(acc1, [-2 * alpha * vel[0], -2 * alpha * vel[1] - alpha**2 * pos[1]], atol=tol)
    x_rest = np.asarray(plain.phases[0].impact(_random_states(1, seed=3)[0], theta)).ravel()
    pos = np.asarray(plain.feet(x_rest, theta)).ravel()
    x_rest[1] -= pos[3]  # the right foot on the ground, at rest: both dynamics agree
    same = [np.asarray(d.phases[0].ode(x_rest, u, theta)) for d in (plain, stab)]
    assert np.allclose(*same, atol=1e-9)


def test_knee_flexion_puts_foot_behind_knee(dyn, model):
    q = np.array([0, 0.9, 0, 0.0, 0.5, 0.0, 0.5])
    pts = np.asarray(dyn.bodies(q, model.theta()))
    knee_l, foot_l = pts[:, 1], pts[:, 2]
    assert foot_l[0] < knee_l[0]
    assert np.isclose(np.hypot(*(foot_l - knee_l)), 0.434)
    assert np.isclose(knee_l[1], 0.9 - 0.422)


def test_passive_reset_forces_716(model, dyn):
    b = np.array(model.bounds())
    x = np.zeros(14)
    x[4], x[6] = b[2] - 0.01, b[7] + 0.02
    pas = np.asarray(dyn.passive(x, model.theta())).ravel()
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


@pytest.mark.parametrize("j", [0, 1])
def test_projection_puts_the_stance_foot_back_and_is_the_identity_on_the_contact(dyn, j):
    """``project`` (applied at each shooting node) returns a drifted state to the ground with the
    foot at rest (one Newton step in height: the error squared); a state on the contact is left
    alone."""
    model = random_patient(5 + j)
    theta = model.theta()
    ph = dyn.phases[j]
    foot = (2, 3) if STANCE[j] == "right" else (0, 1)
    vel = (6, 7) if STANCE[j] == "right" else (4, 5)
    for x in _random_states(4, seed=20 + j):
        on = np.asarray(ph.impact(x, theta)).ravel()
        on[1] -= np.asarray(dyn.feet(on, theta)).ravel()[foot[1]]
        assert np.allclose(np.asarray(ph.project(on, theta)).ravel(), on, atol=1e-12)
        drifted = on.copy()
        drifted[1] -= 1.5e-3
        drifted[7:] += 0.01 * np.random.default_rng(j).normal(size=7)
        back = np.asarray(ph.project(drifted, theta)).ravel()
        f = np.asarray(dyn.feet(back, theta)).ravel()
        assert abs(f[foot[1]]) < 0.05 * 1.5e-3
        assert np.allclose(f[list(vel)], 0, atol=1e-12)
        twice = np.asarray(dyn.feet(np.asarray(ph.project(back, theta)).ravel(), theta)).ravel()
        assert abs(twice[foot[1]]) < 1e-7


@pytest.mark.parametrize("seed", [0, 1])
def test_the_left_stance_is_the_right_one_in_the_mirror(dyn, seed):
    """Phase 2's right-hand side, ground reaction, impact map, projection and swing height are
    phase 1's through the legs' mirror (mirror.py), at random asymmetric patients and states."""
    theta = random_patient(seed).theta()
    rng = np.random.default_rng(seed + 20)
    xs, ts = ca.SX.sym("x", 14), ca.SX.sym("t", len(theta))
    swing = [ca.Function(f"sw{j}", [xs, ts], [dyn.feet(xs, ts)[1 + 2 * j]]) for j in range(2)]
    right, left = dyn.phases
    X, U, T = X_MIRROR, U_MIRROR, THETA_MIRROR
    with_u = [(right.ode, left.ode, [X]), (right.ground_reaction, left.ground_reaction, [None])]
    without_u = [(right.impact, left.impact, [X]), (right.project, left.project, [X]), (swing[0], swing[1], [None])]
    for x in _random_states(5, seed):
        u = rng.uniform(-1, 1, 4)
        for f, own, out in with_u:
            a, b = (np.asarray(g(x, u, theta)).ravel() for g in (own, mirrored(f, [X, U, T], out, "m")))
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(a).max()), own.name()
        for f, own, out in without_u:
            a, b = (np.asarray(g(x, theta)).ravel() for g in (own, mirrored(f, [X, T], out, "m")))
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12), own.name()
    # Right and left differ, so the identity is not that of a symmetric state.
    assert not np.allclose(np.asarray(right.ode(x, u, theta)), np.asarray(left.ode(x, u, theta)))


def test_only_a_symmetric_topology_is_mirrored(model):
    assert is_symmetric(Topology.of(model))
    hl, kl, hr, kr = Topology.of(model).passive
    assert not is_symmetric(Topology((hl, not kl, hr, kr)))
