"""Physical checks of a solution of (7.32), independent of what IPOPT reports.

Between the shooting nodes the trajectory is re-integrated finely, so a foot that dips under
the ground, or a ground that pulls the stance foot down or lets it slip ((7.20), (7.21) hold for
every t, not only at the nodes), between two nodes is caught too.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics.multibody import NQ, NX, WalkerDynamics
from ..dynamics.planar_chain import GRAVITY
from ..model.parameters import SEGMENT_NAMES, THETA_INDEX
from ..model.state import Q
from ..transcription.multiple_shooting import rk4_interval
from .gait_constraints import CYCLIC_POSTURE, CYCLIC_VELOCITIES, FVXL, FVXR, FVYL, FVYR, FYL, FYR
from .solution import GaitSolution

FEET_Y = (FYL, FYR)
NEWEST_CHECK = "friction_cone_between_nodes"
"""The check added last (2026-12-24): a stored solution whose checks lack it was checked before it
existed, and is checked again before it is used (``bilevel.worst_case.usable``)."""


@dataclass(frozen=True)
class CheckTolerances:
    penetration_m: float = 1e-3
    """How far a foot may be below the ground (integration drift of the stance foot)."""
    force_N: float = 1e-3
    cyclic: float = 1e-5
    full_state_cyclic: float = 1e-3
    """(rad, m, rad/s) Looser than ``cyclic``: the entries (7.27)–(7.28) leave free are fixed
    by the stance foot at rest, through the leg's Jacobian, which is ill-conditioned near a
    straight knee (the thesis patient's gaits: below 1e-7)."""
    rest_m_s: float = 1e-6
    samples_per_interval: int = 8
    between_nodes_force_of_weight: float = 0.01
    """How far below zero λ_y, or beyond the friction cone, the fine re-integration between the nodes may
    go, as a share of body weight: its difference from the OCP's own RK4 steps (legitimate gaits of the
    audited children stay above 0.3 body weights)."""


def dense_integrators(dyn: WalkerDynamics, odes: list[ca.Function], n: int, substeps: int,
                      samples: int) -> list[ca.Function]:
    """Per phase, RK4 with ``samples × substeps`` steps per interval that returns the state at
    every ``substeps``-th step, mapped over the n intervals: one call per phase."""
    xs, th = ca.SX.sym("x", NX), ca.SX.sym("theta", odes[0].size1_in(2))
    ident = ca.Function("state", [xs, th], [xs])
    return [rk4_interval(ode, samples * substeps, f"dense_{j}", ident).map(n) for j, ode in enumerate(odes)]


def dense_states(dyn: WalkerDynamics, sol: GaitSolution, substeps: int, samples: int,
                 integrators: list[ca.Function] | None = None) -> list[np.ndarray]:
    """States re-integrated by RK4 at ``samples`` points inside each shooting interval
    (all intervals of a phase at once, from their own nodes)."""
    b = np.asarray(sol.theta)
    n = len(sol.phases[0].t) - 1
    integrators = integrators or dense_integrators(dyn, [ph.ode for ph in dyn.phases], n, substeps, samples)
    out = []
    for j, ph in enumerate(sol.phases):
        t, X, U = np.asarray(ph.t), np.asarray(ph.x), np.asarray(ph.u)
        _, obs = integrators[j](X[:-1].T, U[:-1].T, U[1:].T, np.diff(t)[None, :], b)
        obs = np.asarray(obs).reshape(NX, len(t) - 1, samples * substeps)
        out.append(obs[:, :, substeps - 1::substeps].reshape(NX, -1).T)
    return out


def _dense_ground_reaction(dyn: WalkerDynamics, u: list[list[float]], dense: np.ndarray, theta: np.ndarray,
                           phase: int, samples: int) -> np.ndarray:
    """λ (4.6) at the re-integrated states inside each interval, the control linear between its nodes."""
    U = np.asarray(u)
    s = (np.arange(samples) + 1) / samples
    inside = (U[:-1, None, :] + s[None, :, None] * (U[1:] - U[:-1])[:, None, :]).reshape(-1, U.shape[1])
    grf = dyn.phases[phase].ground_reaction
    return np.asarray(grf.map(inside.shape[0])(dense.T, inside.T, theta)).T


def check_solution(
    dyn: WalkerDynamics, sol: GaitSolution, friction: float, substeps: int,
    tol: CheckTolerances | None = None, integrators: list[ca.Function] | None = None,
) -> dict[str, object]:
    """Evaluate every physical condition; returns measured values and a pass flag each.
    ``integrators``: ``dense_integrators`` built once (with compiled odes), else built here."""
    tol = tol or CheckTolerances()
    feet_map = dyn.feet
    theta = np.asarray(sol.theta)
    dense = dense_states(dyn, sol, substeps, tol.samples_per_interval, integrators)
    min_y = np.inf
    for j, ph in enumerate(sol.phases):
        pts = np.vstack([np.asarray(ph.x), dense[j]])
        f = np.asarray(feet_map.map(pts.shape[0])(pts.T, theta))
        min_y = min(min_y, float(np.min(f[list(FEET_Y), :])))
    lam = np.vstack([np.asarray(ph.ground_reaction) for ph in sol.phases])
    min_normal = float(np.min(lam[:, 1]))
    cone = float(np.max(np.abs(lam[:, 0]) - friction * lam[:, 1]))
    between = np.vstack([_dense_ground_reaction(dyn, ph.u, dense[j], theta, j, tol.samples_per_interval)
                         for j, ph in enumerate(sol.phases)])
    min_normal_between = float(np.min(between[:, 1]))
    cone_between = float(np.max(np.abs(between[:, 0]) - friction * between[:, 1]))
    weight = sum(float(theta[THETA_INDEX[f"{seg}_mass"]]) for seg in SEGMENT_NAMES) * GRAVITY
    slack_between = tol.between_nodes_force_of_weight * weight
    speed_between = float(max(np.max(np.abs(d[:, NQ:])) for d in dense))
    x0 = np.asarray(sol.phases[0].x[0])
    xT_minus = np.asarray(sol.phases[1].x[-1])
    xT_plus = np.asarray(sol.x_end_plus)
    pos, vel = CYCLIC_POSTURE, CYCLIC_VELOCITIES
    cyc = float(max(np.max(np.abs(x0[pos] - xT_minus[pos])), np.max(np.abs(x0[vel] - xT_plus[vel]))))
    # Full-state cyclicity, which (7.27)–(7.28) are meant to imply (Section 7.2.2).
    full = x0.copy()
    full_end = np.concatenate([xT_minus[:NQ], xT_plus[NQ:]])
    full_end[Q.XP] -= xT_minus[Q.XP] - x0[Q.XP]
    cyc_full = float(np.max(np.abs(full - full_end)))
    after1 = np.asarray(feet_map(np.asarray(sol.phases[1].x[0]), theta)).ravel()
    after2 = np.asarray(feet_map(xT_plus, theta)).ravel()
    rest = float(max(np.max(np.abs(after1[[FVXL, FVYL]])), np.max(np.abs(after2[[FVXR, FVYR]]))))
    checks: dict[str, object] = {
        "min_foot_height_m": min_y,
        "no_ground_penetration": min_y >= -tol.penetration_m,
        "min_vertical_ground_reaction_N": min_normal,
        "vertical_ground_reaction_nonnegative": min_normal >= -tol.force_N,
        "friction_cone_max_excess_N": cone,
        "friction_cone": cone <= tol.force_N,
        "min_vertical_ground_reaction_between_nodes_N": min_normal_between,
        "vertical_ground_reaction_nonnegative_between_nodes": min_normal_between >= -slack_between,
        "friction_cone_max_excess_between_nodes_N": cone_between,
        "friction_cone_between_nodes": cone_between <= slack_between,
        # (7.30) holds for every t in the thesis; like (7.29) it is a simple bound at the nodes here,
        # as in direct multiple shooting, so between them it is reported, not enforced.
        "max_speed_between_nodes": speed_between,
        "cyclicity_max_error": cyc,
        "cyclic": cyc <= tol.cyclic,
        "full_state_cyclicity_max_error": cyc_full,
        # At a straight stance knee the leg's Jacobian is singular and (7.27)–(7.28) no longer
        # imply it: a 20 kg child's best treatment (knees allowed to −10°) found a gait whose
        # stance hip and knee start at 2.4 and 8.2 rad/s and end at −4.3 and −4.2, not periodic.
        "full_state_cyclic": cyc_full <= tol.full_state_cyclic,
        "impact_stance_foot_speed_m_s": rest,
        "impact_leaves_stance_foot_at_rest": rest <= tol.rest_m_s,
    }
    checks["all_passed"] = all(v for k, v in checks.items() if isinstance(v, bool))
    return checks
