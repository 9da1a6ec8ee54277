"""How far a gait solution lies from a measured gait: the upper level's objective of calibration.

Residuals are each fitted curve (hip and knee flexion of both sides, ``FITTED_CURVES``) on that
side's own normalised cycle, model minus measured in degrees, and each side's step time in units
of ``STEP_TIME_SCALE_S`` (so a 10 ms timing error weighs as much as 1° on one sample of a curve).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..measured.gait import FITTED_CURVES, GaitCycles, MeasuredGait, model_cycles
from ..model.parameters import SIDES
from ..ocp.solution import GaitSolution

POINTS = 51
"""Samples of the normalised cycle, 0 %, 2 %, …, 100 %."""
STEP_TIME_SCALE_S = 0.01
POOR_FIT_RMS_DEG = 5.0
"""Above this RMS on any fitted curve the fit is poor: errors over 5° are where McGinley et al.
(Gait & Posture 29 (2009) 360–369) find kinematic data misleading for clinical interpretation."""

POOR_FIT_LARGEST_DEG = 10.0
"""Above this largest difference on any fitted curve the fit is poor too, whatever its RMS: twice the
RMS limit, since an RMS over the cycle hides a missed peak (a swing peak 13° off is 4.7° RMS)."""
POOR_FIT_STEP_TIME = 0.10
"""Above this relative difference of a step time the fit is poor: the cadence weighs little in the
misfit (one 10 ms residual against 51 samples per curve), so it is judged on its own."""


def poor_fit_because(rms_deg: dict[str, float], largest_deg: dict[str, float],
                     step_times: dict[str, dict[str, float | None]]) -> list[str]:
    """Each way the fit misses the measured gait beyond its limit, in words; empty for a good fit."""
    words = [f"{k.replace('_', ' ')} {v:.1f}° RMS (limit {POOR_FIT_RMS_DEG:g}°)"
             for k, v in rms_deg.items() if v > POOR_FIT_RMS_DEG]
    words += [f"{k.replace('_', ' ')} {v:.1f}° at the largest difference (limit {POOR_FIT_LARGEST_DEG:g}°)"
              for k, v in largest_deg.items() if v > POOR_FIT_LARGEST_DEG]
    for side, t in step_times.items():
        m, model = t.get("measured_s"), t.get("model_s")
        if m and model is not None and abs(model - m) > POOR_FIT_STEP_TIME * m:
            words.append(f"{side} step time {model:.2f} s against {m:.2f} s measured "
                         f"({100 * abs(model - m) / m:.0f} %, limit {100 * POOR_FIT_STEP_TIME:.0f} %)")
    return words


def stored_poor_fit_because(result: Mapping[str, Any]) -> list[str]:
    """``poor_fit_because`` of a stored calibration result, judged again by today's limits where it was
    stored before they existed (its RMS, largest differences and step times are in it)."""
    if "poor_fit_because" in result:
        return list(result["poor_fit_because"])
    return poor_fit_because(result.get("rms_deg") or {}, result.get("max_difference_deg") or {},
                            result.get("step_times") or {})


@dataclass(frozen=True)
class Misfit:
    """The measured gait's cycles, and the misfit of a solution to them."""

    measured: GaitCycles

    @classmethod
    def of(cls, gait: MeasuredGait) -> Misfit:
        return cls(gait.cycles(POINTS))

    def residuals(self, sol: GaitSolution) -> np.ndarray:
        model = model_cycles(sol, POINTS)
        parts = [model.curves[c] - self.measured.curves[c] for c in FITTED_CURVES.values()]
        # A model gait has both step times (model_cycles); a recording may lack one.
        steps = [(mt - m) / STEP_TIME_SCALE_S for s in SIDES
                 if (m := self.measured.step_time_s.get(s)) is not None and (mt := model.step_time_s[s]) is not None]
        return np.concatenate([*parts, np.asarray(steps, dtype=float)])

    def value(self, sol: GaitSolution) -> float:
        """Mean squared residual (deg²): what the upper level minimises."""
        r = self.residuals(sol)
        return float(np.mean(r**2)) if np.all(np.isfinite(r)) else math.inf

    def rms_deg(self, sol: GaitSolution) -> dict[str, float]:
        """RMS difference (°) of each fitted curve over its cycle, by joint and side."""
        model = model_cycles(sol, POINTS)
        return {k: float(np.sqrt(np.mean((model.curves[c] - self.measured.curves[c]) ** 2)))
                for k, c in FITTED_CURVES.items()}

    def max_difference_deg(self, sol: GaitSolution) -> dict[str, float]:
        """Largest |model − measured| (°) of each fitted curve over its cycle: what an RMS over
        the whole cycle hides (a swing peak missed by 15° over a tenth of the cycle is 4.7° RMS)."""
        model = model_cycles(sol, POINTS)
        return {k: float(np.max(np.abs(model.curves[c] - self.measured.curves[c]))) for k, c in FITTED_CURVES.items()}

    def step_times(self, sol: GaitSolution) -> dict[str, dict[str, float | None]]:
        model = model_cycles(sol, POINTS)
        return {s: {"measured_s": self.measured.step_time_s.get(s), "model_s": model.step_time_s[s]} for s in SIDES}
