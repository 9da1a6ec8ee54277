"""A kinematic initial guess for (7.32) that needs no stored solution.

Two steps of length x_end/2 by inverse kinematics of the patient's own legs: the stance knee
keeps a flexion just inside its virtual bound (so the passive forces of (4.17) stay small and
(7.19) holds), the hip moves on the arc this leg allows around the fixed stance foot, the swing
foot follows a raised cosine, the trunk stays upright. Velocities are time derivatives of that
path; the controls are the least-squares fit of the path's accelerations through the phase
dynamics (q̈ is affine in u), clipped to [−1, 1]. Phase durations scale with √(leg length/g).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..model.patient import PatientModel
from ..model.state import NQ, SIDE_Q, Q
from .layout import Layout

LIFT_FRACTION = 0.06
"""Swing-foot clearance as a fraction of leg length (5 cm for the thesis patient)."""
KNEE_MARGIN = 0.15
"""Stance knee flexion above the lower virtual bound, rad (7.19 needs ≥ 0.077 for ε=0.1, c=30)."""


def leg_ik(dx: float, dy: float, l1: float, l2: float, min_flex: float) -> tuple[float, float]:
    """Thigh angle from the vertical and knee flexion that put the foot at (dx, dy) from the hip.

    The foot is behind the knee (flexion positive); an unreachable point is approached with
    the knee at ``min_flex``.
    """
    r2 = dx * dx + dy * dy
    cos_k = (r2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    knee = math.acos(min(1.0, max(-1.0, cos_k)))
    knee = max(knee, min_flex)
    beta = math.atan2(dx, -dy)
    gamma = math.atan2(l2 * math.sin(knee), l1 + l2 * math.cos(knee))
    return beta + gamma, knee


def reach(l1: float, l2: float, knee: float) -> float:
    """Hip–foot distance at knee flexion ``knee`` (law of cosines)."""
    return math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(knee))


class KinematicGait:
    """The prescribed two-step motion q(t) for one patient at its own virtual bounds."""

    def __init__(self, model: PatientModel, duration_scale: float = 1.0, lift_scale: float = 1.0) -> None:
        self.model = model
        self.legs = {
            s: (getattr(model, f"thigh_{s}").length, getattr(model, f"shank_{s}").length)
            for s in ("left", "right")
        }
        knee_lo = {s: model.value(f"knee_{s}_lower") for s in ("left", "right")}
        knee_hi = {s: model.value(f"knee_{s}_upper") for s in ("left", "right")}
        self.flex = {
            s: min(knee_lo[s] + KNEE_MARGIN, 0.5 * (knee_lo[s] + knee_hi[s])) for s in ("left", "right")
        }
        self.step = model.gait.x_end / 2
        leg = max(sum(v) for v in self.legs.values())
        self.lift = LIFT_FRACTION * leg * lift_scale
        d = {s: reach(*self.legs[s], self.flex[s]) for s in self.legs}
        half = self.step / 2
        self.height0 = min(math.sqrt(max(d[s] ** 2 - half**2, 1e-4)) for s in d)
        self.reach = d
        mean_bound = 0.5 * (knee_lo["left"] + knee_lo["right"])
        self.phase_duration = max(0.2, 0.6 - 0.6 * mean_bound) * math.sqrt(leg / 0.856) * duration_scale

    def q(self, phase: int, s: float) -> np.ndarray:
        """Generalized coordinates at phase ``phase`` (0, 1) and normalized time s ∈ [0, 1]."""
        stance, swing = ("right", "left") if phase == 0 else ("left", "right")
        L = self.step
        xp = L * (phase + s)
        x_stance = L * (phase + 0.5)
        x_swing = L * (phase - 0.5) + 2 * L * 0.5 * (1 - math.cos(math.pi * s))
        y_swing = self.lift * math.sin(math.pi * s) ** 2
        yp = math.sqrt(max(self.reach[stance] ** 2 - (xp - x_stance) ** 2, self.height0**2))
        q = np.zeros(NQ)
        q[Q.XP], q[Q.YP] = xp, yp
        for side, (fx, fy) in ((stance, (x_stance, 0.0)), (swing, (x_swing, y_swing))):
            hip, knee = leg_ik(fx - xp, fy - yp, *self.legs[side], self.flex[side])
            q[SIDE_Q[side][0]], q[SIDE_Q[side][1]] = hip, knee
        return q

    def qdd(self, phase: int, s: float) -> np.ndarray:
        """q̈ of the path by a central second difference (one-sided at the phase ends)."""
        d = 1e-3
        T = self.phase_duration
        c = min(max(s, d), 1.0 - d)
        return (self.q(phase, c + d) - 2 * self.q(phase, c) + self.q(phase, c - d)) / (d * T) ** 2

    def x(self, phase: int, s: float) -> np.ndarray:
        """State (q, q̇); q̇ by a central difference of the path (exact up to O(δ²))."""
        d = 1e-5
        T = self.phase_duration
        lo, hi = max(s - d, 0.0), min(s + d, 1.0)
        qd = (self.q(phase, hi) - self.q(phase, lo)) / ((hi - lo) * T)
        return np.concatenate([self.q(phase, s), qd])


def fitted_controls(ode: ca.Function, x: np.ndarray, qdd: np.ndarray, b: np.ndarray) -> np.ndarray:
    """u ∈ [−1, 1]⁴ whose accelerations ode(x, u, θ = b) come closest to ``qdd`` (least squares)."""
    a = np.asarray(ode(x, np.zeros(4), b)).ravel()[NQ:]
    B = np.column_stack([np.asarray(ode(x, e, b)).ravel()[NQ:] - a for e in np.eye(4)])
    u, *_ = np.linalg.lstsq(B, qdd - a, rcond=None)
    return np.clip(u, -1.0, 1.0)


VARIANTS = ((1.0, 1.0), (0.85, 1.0), (1.2, 1.0), (1.0, 2.0))
"""(duration, lift) scales of the guesses ``solve_from_guess`` tries in turn: the first, then a
quicker, a slower and a higher-stepping gait, where the NLP converged to a gait that fails the
physical checks (a local solution whose swing foot lands through the ground between nodes)."""


def kinematic_guess(model: PatientModel, layout: Layout, odes: tuple[ca.Function, ca.Function],
                    duration_scale: float = 1.0, lift_scale: float = 1.0) -> np.ndarray:
    """The primal vector w of the NLP for the kinematic gait of ``model`` (at its own p)."""
    gait = KinematicGait(model, duration_scale, lift_scale)
    n = layout.n
    bb = model.theta()
    X, U = [], []
    for j in range(2):
        xs = [gait.x(j, k / n) for k in range(n + 1)]
        X.append(np.column_stack(xs))
        U.append(
            np.column_stack([fitted_controls(odes[j], xs[k], gait.qdd(j, k / n), bb) for k in range(n + 1)])
        )
    return layout.pack(X, U, np.full(2, gait.phase_duration))
