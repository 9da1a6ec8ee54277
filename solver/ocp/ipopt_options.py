"""IPOPT's four option sets for the gait OCP (7.32): cold starts from the kinematic guess and warm
starts from a neighbouring solution (``GaitOCP.solve`` picks one), and the step that separates near
from far warm starts."""

from __future__ import annotations

from ..transcription.multiple_shooting import Options
from .options import OCPOptions

NEAR_STEP = 0.25
"""Largest change of p (any component, in its homotopy step ``p_step``: 1° for an angle) for
which a warm start uses the fast option set."""


def ipopt_option_sets(o: OCPOptions) -> dict[str, Options]:
    """'cold', 'cold_monotone', 'warm', 'warm_near' and 'warm_patient', by the name ``GaitOCP.solve``
    takes as ``kind``."""
    base: Options = {
        "ipopt.tol": o.tol,
        "ipopt.constr_viol_tol": o.tol,
        "ipopt.max_iter": o.max_iter,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_wall_time": o.max_wall_s,
        "print_time": False,
        # IPOPT meets points where an evaluation gives NaN (a leg folded through itself) and cuts
        # its step; CasADi's warning for each went to stderr and the workers' logs as noise.
        "show_eval_warnings": False,
        "ipopt.linear_solver": "mumps",
        # lam_p, which CasADi computes after every solve from the Lagrangian's gradient in θ, is
        # not used (ocp/sensitivity.py takes dφ/dθ itself); it warned "Failed to calculate
        # multipliers" on stderr after some solves.
        "calc_lam_p": False,
    }

    def warm_start(mu_init: float, push: float) -> Options:
        """From a neighbouring solution, primal and dual, the barrier from ``mu_init`` and the point
        ``push`` inside its bounds."""
        return {**base, "ipopt.max_iter": o.warm_max_iter, "ipopt.warm_start_init_point": "yes",
                "ipopt.mu_init": mu_init, "ipopt.warm_start_bound_push": push,
                "ipopt.warm_start_mult_bound_push": push, "ipopt.warm_start_slack_bound_push": push}

    # From the kinematic guess the adaptive barrier update converges more often (it solved
    # the +20 % mass patient where the monotone one did not); monotone is the fallback.
    return {
        "cold": {**base, "ipopt.mu_strategy": "adaptive"},
        "cold_monotone": base,
        # A warm start from a solution more than NEAR_STEP away: monotone barrier. The adaptive
        # update below took 3.75° homotopy steps 20° → 5° to another local solution (φ 0.3049
        # instead of 0.2744 at 5°); this one follows g(p). From mu_init 1e-7, the point pushed
        # 1e-9 into its bounds: where an inequality leaves its bound along the step, its slack
        # grows by a factor per iteration from the push, and mu 1e-5 with a 1e-6 push spent 15–20
        # iterations there. 1e-7 took 32 % fewer iterations on 65 homotopies of 17 patients
        # (benchmarks/population.py's, seeds 0 and 1), with the same gaits at the end on 64; on the
        # 65th (the thesis patient's left knee 20° → 5° in 4 steps) the gait that 16 steps reach,
        # where 1e-5 jumped to another (φ 0.390192 against 0.390219).
        "warm": warm_start(1e-7, 1e-9),
        # The homotopy in θ between patients (homotopy/between_patients.py), which finds a new
        # child's g(p_pre) from a reference gait: monotone from mu_init 1e-5, a 1e-6 push, as
        # "warm" was before. With "warm"'s settings 5 of 15 population children reached other
        # pre-operative gaits (φ 0.4679 → 0.4677, 0.5613 → 0.5616, …), and a plan from one of
        # them moved 0.8 %; which of the two a finer homotopy in θ reaches was not measured.
        "warm_patient": warm_start(1e-5, 1e-6),
        # Within NEAR_STEP: 4–5 iterations on 1° steps (monotone: 7). On 2° steps it took 7–10
        # (monotone 12–18) but once landed on another local solution (φ 0.2749 instead of
        # 0.2643 at (3°, 5°)), so it is kept to 1°.
        "warm_near": {**warm_start(1e-6, 1e-8), "ipopt.mu_strategy": "adaptive"},
    }
