"""A ``switched_gait`` job: the free-phase walk of Section 7.1 (Chapter 5's switched OCP).

The simplest walker of (7.13) with its own parameters (masses 1 kg, legs 1 m); the patient's
7-body model is not used: the thesis applies the switched approach to the simplest walker only.
"""

from __future__ import annotations

import dataclasses

from service.job_results import SwitchedResult
from service.job_types import SwitchedOptions
from solver.problems.switched_walker import WALKER_OPTIONS, switched_summary, switched_trajectory, switched_walker
from solver.summaries import Progress


def run_switched(options: SwitchedOptions, progress: Progress) -> SwitchedResult:
    opts = WALKER_OPTIONS
    if options.homotopy_iterations:
        k = options.homotopy_iterations
        opts = dataclasses.replace(opts, gamma_acc=opts.gamma0 * opts.rho ** (k - 1) * (1 + 1e-9))
    res = switched_walker(options.indicators, opts, progress, steps=options.guess_steps)
    out = SwitchedResult(**switched_summary(res))
    out["trajectory"] = switched_trajectory(res)
    out["model"] = "the simplest walker (7.13): masses 1 kg, legs 1 m"
    return out
