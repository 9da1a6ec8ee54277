"""Each side's gait cycle from its own initial contact, the convention of clinical gait analysis:
the sagittal angles on 51 points (0, 2, …, 100 %) and the events in % of that cycle.

For a model solution the right foot makes contact at 0 and T2 and the left at T1 (Section 7.2);
the trailing foot leaves the ground at the leading foot's contact (the impact (4.7)), so the
model walks without double support. For a measured gait the events come from the recording.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..measured.gait import PELVIS_FORWARD_OF_TRUNK_DEG, Channel, MeasuredGait, solution_angles
from ..ocp.solution import GaitSolution

POINTS = 51
"""Samples per cycle: every 2 % as the normative set (and the GVS of Baker et al. 2009)."""
PHASE = np.linspace(0.0, 1.0, POINTS)
PERCENT = 100.0 * PHASE


@dataclass(frozen=True)
class SideCycle:
    """One side's cycle. ``curves``: hip_flexion, knee_flexion and, where known, trunk_tilt (the
    model's trunk, which is one body with its pelvis: −φ_p) or pelvic_tilt (a lab's pelvis), in
    degrees with clinical signs (the model's hip as a lab measures it, measured/gait.py); events in
    % of the cycle."""

    side: str
    curves: dict[str, np.ndarray]
    foot_off_percent: float | None
    opposite_foot_off_percent: float | None
    opposite_foot_contact_percent: float | None
    stride_time_s: float | None
    step_time_s: float | None
    """From the other foot's initial contact to this one's."""

    @property
    def stance_percent(self) -> float | None:
        return self.foot_off_percent

    @property
    def double_support_percent(self) -> float | None:
        """Initial double support (to opposite foot off) plus terminal (opposite contact to foot off)."""
        fo, ofo, ofc = self.foot_off_percent, self.opposite_foot_off_percent, self.opposite_foot_contact_percent
        if fo is None or ofo is None or ofc is None:
            return None
        return ofo + max(fo - ofc, 0.0)

    @property
    def single_support_percent(self) -> float | None:
        ofo, ofc = self.opposite_foot_off_percent, self.opposite_foot_contact_percent
        return None if ofo is None or ofc is None else ofc - ofo


def solution_cycles(sol: GaitSolution) -> dict[str, SideCycle]:
    """Both sides of a model gait, sampled by cubic Hermite between the shooting nodes."""
    T1, T2 = sol.T1, sol.T2
    out = {}
    for side, start, stance, step in (("right", 0.0, T1, T2 - T1), ("left", T1, T2 - T1, T1)):
        a = solution_angles(sol, np.mod(start + PHASE * T2, T2) if start else np.minimum(PHASE * T2, T2))
        curves = {"hip_flexion": a[f"hip_flexion_{side}"], "knee_flexion": a[f"knee_flexion_{side}"],
                  "trunk_tilt": a[Channel.pelvis_tilt] - PELVIS_FORWARD_OF_TRUNK_DEG}
        out[side] = SideCycle(side, curves, foot_off_percent=100 * stance / T2, opposite_foot_off_percent=0.0,
                              opposite_foot_contact_percent=100 * stance / T2, stride_time_s=T2, step_time_s=step)
    return out


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def measured_cycles(g: MeasuredGait) -> dict[str, SideCycle]:
    """Both sides of a recording: curves averaged over its complete cycles (MeasuredGait.cycles),
    events averaged over the cycles that hold them."""
    c = g.cycles(POINTS)
    out = {}
    for side, other in (("left", "right"), ("right", "left")):
        curves = {"hip_flexion": c.curves[f"hip_flexion_{side}"], "knee_flexion": c.curves[f"knee_flexion_{side}"]}
        if Channel.pelvis_tilt in g.angles:
            curves["pelvic_tilt"] = _pelvis_on(g, c.kept.get(side, []))
        fo, ofo, ofc = [], [], []
        for a, b in c.kept.get(side, []):
            pct = (lambda t, a=a, b=b: 100 * (t - a) / (b - a))
            fo += [pct(t) for t in g.offs(side) if a < t < b][:1]
            ofo += [pct(t) for t in g.offs(other) if a <= t < b and pct(t) < 50][:1]
            ofc += [pct(t) for t in g.strikes(other) if a < t < b][:1]
        out[side] = SideCycle(side, curves, _mean(fo), _mean(ofo), _mean(ofc), c.stride_time_s.get(side),
                              c.step_time_s.get(side))
    return out


def _pelvis_on(g: MeasuredGait, kept: list[tuple[float, float]]) -> np.ndarray:
    """The pelvis averaged over a side's kept cycles where it has no gap."""
    rows = []
    for a, b in kept:
        v = np.interp(a + PHASE * (b - a), g.t, g.angles[Channel.pelvis_tilt])
        if np.all(np.isfinite(v)):
            rows.append(v)
    return np.mean(rows, axis=0) if rows else np.full(POINTS, np.nan)
