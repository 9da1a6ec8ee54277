"""Transcription and solver settings of the gait OCP (7.32); defaults follow Section 7.2.4."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class OCPOptions:
    """Transcription and solver settings; defaults follow Section 7.2.4."""

    n_intervals: int = 10
    substeps: int = 4
    """RK4 substeps per interval (docs/fidelity.md: what 4, 6 and 16 give)."""
    landing_substeps: int | None = None
    """RK4 substeps of each phase's last interval, which ends at the swing foot's landing (7.23a),
    (7.25a), at least ``substeps``; None: ``substeps`` (a uniform grid). There the swing knee
    extends into its stiff passive bound (4.17), and with too few substeps IPOPT finds gaits whose
    landing exists only in the discretisation: re-integrated finely, the foot lands under the
    ground (physics_checks.py), and the cold start needs another attempt. The block derivatives
    give each thread one landing interval (block_derivatives.py); the cost per evaluation is
    ``benchmarks/parametric_ocp.py``'s ``landing_evaluation_ratio``. Not the default: with 8, two
    of the worst-case tests reached other local gaits (docs/patients.md)."""
    mirror_phases: bool = True
    """Phase 2's functions are phase 1's through the legs' mirror (mirror.py), where the topology
    is symmetric and the dynamics are the chain's: half the compile, the same NLP up to rounding."""
    tol: float = 1e-6
    max_iter: int = 500
    warm_max_iter: int = 50
    """Iteration limit of a warm start: converging warm starts need far fewer (benchmarks/sweep_fanout.py),
    and one that has not converged by then is halved by the homotopy, which is cheaper than
    letting it run to ``max_iter``."""
    min_phase_duration: float = 0.05
    max_phase_duration: float = 2.0
    max_wall_s: float = 600.0
    compile: bool = True
    """Compile the phase dynamics to C (cached on disk); False runs CasADi's SX virtual machine."""
    threads: int = 2
    """Threads that evaluate the shooting intervals and the ground reactions, whose derivatives
    are most of an IPOPT iteration (benchmarks/gait_ocp.py)."""

    dynamics: str = "chain"
    """'chain': the planar chain in θ (planar_chain.py), one graph per topology; 'biorbd': RBDL
    through biorbd-casadi with the patient's segment numbers baked in, one graph per patient
    (the transcription before θ, kept for benchmarks/parametric_ocp.py)."""
    contact_projection: bool = True
    """Put each shooting interval's end state back on the stance-foot contact (multibody.py)."""
    contact_stabilisation: float = 0.0
    """Baumgarte's α (1/s) for the stance-foot contact (multibody.py); 0 integrates (4.6) as is."""

    block_derivatives: bool = True
    """Assemble IPOPT's Hessian and Jacobian from per-interval blocks (block_derivatives.py)
    instead of CasADi's whole-NLP colouring: fewer directions per interval, so cheaper Hessian and
    Jacobian evaluations (benchmarks/gait_ocp.py, docs/speed.md)."""

    @property
    def landing(self) -> int:
        """The RK4 substeps of each phase's landing interval (``landing_substeps``, at least ``substeps``)."""
        return self.substeps if self.landing_substeps is None else max(self.substeps, self.landing_substeps)

    def __post_init__(self) -> None:
        if not isinstance(self.n_intervals, int) or self.n_intervals < 2:
            raise ValueError(f"n_intervals: must be an integer ≥ 2, got {self.n_intervals!r}")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps: must be an integer ≥ 1, got {self.substeps!r}")
        if self.landing_substeps is not None and (not isinstance(self.landing_substeps, int)
                                                  or self.landing_substeps < 1):
            raise ValueError(f"landing_substeps: must be an integer ≥ 1 or None, got {self.landing_substeps!r}")
        if not isinstance(self.threads, int) or self.threads < 1:
            raise ValueError(f"threads: must be an integer ≥ 1, got {self.threads!r}")
        if not isinstance(self.warm_max_iter, int) or self.warm_max_iter < 1:
            raise ValueError(f"warm_max_iter: must be an integer ≥ 1, got {self.warm_max_iter!r}")
        if not (self.tol > 0 and math.isfinite(self.tol)):
            raise ValueError(f"tol: must be positive, got {self.tol!r}")
        if not 0 < self.min_phase_duration < self.max_phase_duration:
            raise ValueError("min_phase_duration: must be positive and below max_phase_duration")
        if self.dynamics not in ("chain", "biorbd"):
            raise ValueError(f"dynamics: must be 'chain' or 'biorbd', got {self.dynamics!r}")
        if not (self.contact_stabilisation >= 0 and math.isfinite(self.contact_stabilisation)):
            raise ValueError(f"contact_stabilisation: must be ≥ 0, got {self.contact_stabilisation!r}")
