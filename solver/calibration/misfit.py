"""How far a gait solution lies from a measured gait: the upper level's objective of calibration.

Residuals are each fitted curve (hip and knee flexion of both sides, ``FITTED_CURVES``) on that
side's own normalised cycle, model minus measured in degrees, and each side's step time in units
of ``STEP_TIME_SCALE_S`` (so a 10 ms timing error weighs as much as 1° on one sample of a curve).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
