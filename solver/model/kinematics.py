"""Forward kinematics of the 7-body walker in numpy, and a gait cycle resampled for drawing.

The same joint points as the biorbd model of :mod:`solver.model.biomod` (tested against
``WalkerDynamics.bodies``) without building it: q = (x_p, y_p, φ_p, φ_h,l, φ_k,l, φ_h,r, φ_k,r)
of (7.15); a thigh points along φ_p + φ_h from the hip, a shank along φ_p + φ_h − φ_k from the
knee (the shank frame is turned by π, so knee flexion puts the foot behind the knee).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..ocp.solution import GaitSolution
from .patient import PatientModel
from .state import NQ, PELVIS, SIDE_Q, Q

POINT_NAMES = ("hip", "knee_left", "foot_left", "knee_right", "foot_right", "trunk_top")
"""Columns of :func:`joint_points`; the trunk is drawn to twice its centre of mass."""


def _down(angle: np.ndarray, length: float) -> np.ndarray:
    """The vector of a segment of ``length`` hanging at ``angle`` from the downward vertical."""
    return length * np.stack([np.sin(angle), -np.cos(angle)], axis=-1)


def joint_points(model: PatientModel, q: np.ndarray) -> np.ndarray:
    """(…, 6, 2) positions in m of ``POINT_NAMES`` for generalized coordinates q (…, 7)."""
    q = np.asarray(q, dtype=float)
    hip, trunk = q[..., PELVIS], q[..., Q.PHI_P]
    cols = [hip]
    for side, (ih, ik) in SIDE_Q.items():
        thigh_angle = trunk + q[..., ih]
        knee = hip + _down(thigh_angle, getattr(model, f"thigh_{side}").length)
        foot = knee + _down(thigh_angle - q[..., ik], getattr(model, f"shank_{side}").length)
        cols += [knee, foot]
    cols.append(hip - _down(trunk, 2 * model.upper_body.com[1]))
    return np.stack(cols, axis=-2)


@dataclass(frozen=True)
class CycleSamples:
    """One gait cycle at evenly spaced times: t (n,), q (n, 7) and the joint points (n, 6, 2)."""

    t: np.ndarray
    q: np.ndarray
    points: np.ndarray


def _hermite(t: np.ndarray, t0: float, t1: float, q0: np.ndarray, q1: np.ndarray,
             v0: np.ndarray, v1: np.ndarray) -> np.ndarray:
    h = t1 - t0
    s = ((t - t0) / h)[:, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1


def refine_nodes(sol: GaitSolution, substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) at every shooting node and ``substeps`` − 1 evenly spaced times inside each
    interval, times strictly increasing: T1 once, from phase 2's first node (q is continuous at the
    impact, (4.7) changes only q̇), and T2 from phase 2's last."""
    if substeps < 1:
        raise ValueError(f"substeps: need at least 1, got {substeps}")
    ts, qs = [], []
    for ph in sol.phases:
        tn, x = np.asarray(ph.t), np.asarray(ph.x)
        for k in range(len(tn) - 1):
            t = tn[k] + (tn[k + 1] - tn[k]) * np.arange(substeps) / substeps
            ts.append(t)
            qs.append(_hermite(t, tn[k], tn[k + 1], x[k, :NQ], x[k + 1, :NQ], x[k, NQ:], x[k + 1, NQ:]))
    last = sol.phases[-1]
    ts.append(np.asarray(last.t[-1:]))
    qs.append(np.asarray(last.x[-1:])[:, :NQ])
    return np.concatenate(ts), np.vstack(qs)


def positions_at(sol: GaitSolution, t: np.ndarray) -> np.ndarray:
    """q (len(t), 7) at times ``t`` in [0, T2]: cubic Hermite between the shooting nodes, from
    their q and q̇ (q is continuous at the impacts; q̇ jumps there, (4.7))."""
    t = np.asarray(t, dtype=float)
    if np.any(t < -1e-12) or np.any(t > sol.T2 + 1e-12):
        raise ValueError(f"t: times must lie in [0, T2] = [0, {sol.T2:.4g}] s")
    q = np.full((len(t), NQ), np.nan)
    for ph in sol.phases:
        tn, x = np.asarray(ph.t), np.asarray(ph.x)
        for k in range(len(tn) - 1):
            last = k == len(tn) - 2 and ph is sol.phases[-1]
            sel = (t >= tn[k]) & ((t <= tn[k + 1] + 1e-12) if last else (t < tn[k + 1]))
            if sel.any():
                q[sel] = _hermite(t[sel], tn[k], tn[k + 1], x[k, :NQ], x[k + 1, :NQ], x[k, NQ:], x[k + 1, NQ:])
    return q


def resample_cycle(sol: GaitSolution, model: PatientModel, n: int = 60) -> CycleSamples:
    """q on ``n`` evenly spaced times of [0, T2) (``positions_at``) and the joint points."""
    if n < 2:
        raise ValueError(f"n: need at least 2 samples, got {n}")
    t = np.linspace(0.0, sol.T2, n, endpoint=False)
    q = positions_at(sol, t)
    return CycleSamples(t=t, q=q, points=joint_points(model, q))
