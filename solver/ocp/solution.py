"""The result of one solve of (7.32): status, objective, phases and trajectories; JSON round-trip."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..summaries import SolutionSummary

STATE_NAMES = (
    "x_p", "y_p", "phi_p", "phi_hip_l", "phi_knee_l", "phi_hip_r", "phi_knee_r",
    "dx_p", "dy_p", "dphi_p", "dphi_hip_l", "dphi_knee_l", "dphi_hip_r", "dphi_knee_r",
)
"""x = (q, q̇) of (7.15); angles in rad, lengths in m."""
CONTROL_NAMES = ("u_hip_l", "u_knee_l", "u_hip_r", "u_knee_r")
PASSIVE_NAMES = ("tau_pass_hip_l", "tau_pass_knee_l", "tau_pass_hip_r", "tau_pass_knee_r")


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (JSON has no NaN or ∞)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    return obj


@dataclass
class PhaseTrajectory:
    """Values at the shooting nodes of one phase; t[0] and t[-1] are its boundaries."""

    t: list[float]
    x: list[list[float]]
    """(N+1) × 14 node states; the last row is the state just before the impact."""
    u: list[list[float]]
    """(N+1) × 4 control nodes (piecewise linear between them)."""
    ground_reaction: list[list[float]]
    """(N+1) × 2 constraint force (λ_x, λ_y) on the stance foot in N, (7.20)–(7.21)."""
    passive: list[list[float]]
    """(N+1) × 4 normalized passive reset forces (7.34)."""
    stance: str


@dataclass
class GaitSolution:
    """One solution of the gait OCP (7.32) for one p (rad)."""

    status: str
    """'success' or 'failed'."""
    reason: str
    """IPOPT's return status (and any check that failed)."""
    p: list[float]
    parameters: list[str]
    bounds: list[float]
    objective: float
    T1: float
    T2: float
    effort: float
    iterations: int
    wall_s: float
    max_constraint_violation: float
    phases: list[PhaseTrajectory]
    x_end_plus: list[float]
    """x(T2⁺) = Δ2(x(T2⁻)), which cyclicity (7.27)–(7.28) compares with x(0)."""
    n_intervals: int
    w: list[float] = field(default_factory=list)
    """The NLP's primal vector, for warm starts."""
    lam_g: list[float] = field(default_factory=list)
    lam_x: list[float] = field(default_factory=list)
    checks: dict[str, Any] = field(default_factory=dict)
    family: str = ""
    theta: list[float] = field(default_factory=list)
    """The patient vector θ the NLP was solved with (``parameters.THETA`` order, solver units)."""
    topology: str = ""
    """The topology family (the NLP graph without the patient): solutions of other patients of
    one topology warm-start each other by homotopy in θ."""
    start: str = ""
    """Where the solve started: 'kinematic guess', 'warm start', 'homotopy', 'patient homotopy from …'."""

    @property
    def success(self) -> bool:
        return self.status == "success"

    @property
    def p_deg(self) -> list[float]:
        """p in each parameter's registry unit: degrees for angles (the usual case), N·m, kg, m …
        for the others (``parameters`` names them)."""
        from ..model.parameters import BY_NAME

        return [BY_NAME[n].to_unit(v) if n in BY_NAME else math.degrees(v)
                for n, v in zip(self.parameters, self.p, strict=True)]

    def summary(self) -> SolutionSummary:
        return {
            "status": self.status,
            "reason": self.reason,
            "p_deg": [round(v, 6) for v in self.p_deg],
            "parameters": list(self.parameters),
            "objective": self.objective,
            "T1": self.T1,
            "T2": self.T2,
            "T2_minus_T1": self.T2 - self.T1,
            "effort": self.effort,
            "iterations": self.iterations,
            "wall_s": self.wall_s,
            "max_constraint_violation": self.max_constraint_violation,
            "checks": self.checks,
        }

    def time_grid(self) -> dict[str, np.ndarray]:
        """Both phases stacked on one time axis (T1 appears twice: before and after impact)."""
        return {
            "t": np.concatenate([np.asarray(ph.t) for ph in self.phases]),
            "x": np.vstack([np.asarray(ph.x) for ph in self.phases]),
            "u": np.vstack([np.asarray(ph.u) for ph in self.phases]),
            "ground_reaction": np.vstack([np.asarray(ph.ground_reaction) for ph in self.phases]),
            "passive": np.vstack([np.asarray(ph.passive) for ph in self.phases]),
        }

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(json_safe(self.to_dict()), allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GaitSolution:
        d = dict(d)
        for k in ("objective", "effort", "max_constraint_violation"):
            if d.get(k) is None:
                d[k] = math.nan
        d["phases"] = [PhaseTrajectory(**ph) for ph in d["phases"]]
        return cls(**d)

    @classmethod
    def from_json(cls, text: str) -> GaitSolution:
        return cls.from_dict(json.loads(text))
