"""A jump of φ(g(p)) beside the upper level's answer: the lower level holds more than one local
gait there, and the answer depends on which one the search followed.

The upper level sees only the gaits its warm starts reach (Assumption 6.4 holds on one branch at a
time). Where two evaluations a hair apart carry gaits of clearly different φ, the answer is no
smooth optimum: a surgeon should not read its p as the place where the outcome is best or worst.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..summaries import Evaluation
from .box import Box

NEAR_FRACTION = 0.02
"""How near an evaluation lies to the answer, as a fraction of each free parameter's range."""
JUMP_FRACTION = 0.05
"""How much φ must differ from the answer's there, as a fraction of |φ|."""
STEEPER = 10.0
"""And how much steeper than any smooth φ of the search the change must be: over that short step,
per range, at least this many times the spread of φ over all the search's evaluations (a smooth φ,
however steep, changes across a range by no more than that spread)."""


def jump_near_answer(evaluations: Sequence[Evaluation], p_best: Sequence[float], value_best: float, box: Box,
                     describe: Callable[[list[float]], str]) -> str:
    """Words for the largest jump of φ within ``NEAR_FRACTION`` of the answer, or '' if none."""
    free = [i for i, w in enumerate(box.width) if w > 0]
    done = [e for e in evaluations if e["status"] == "success" and np.isfinite(e["value"])]
    if not free or not np.isfinite(value_best) or not done:
        return ""
    spread = max(e["value"] for e in done) - min(e["value"] for e in done)
    best = np.asarray(p_best, dtype=float)
    width = np.asarray([box.width[i] for i in free])
    found: tuple[float, Evaluation] | None = None
    for e in done:
        step = float(np.max(np.abs(np.asarray(e["p"], dtype=float)[free] - best[free]) / width))
        jump = abs(e["value"] - value_best)
        if (0 < step <= NEAR_FRACTION and jump > JUMP_FRACTION * max(abs(value_best), 1e-12)
                and jump / step > STEEPER * spread and (found is None or jump > found[0])):
            found = (jump, e)
    if found is None:
        return ""
    e = found[1]
    return (f"φ(g(p)) jumps from {value_best:.4g} at the answer to {e['value']:.4g} at {describe(e['p'])}, "
            f"within {100 * NEAR_FRACTION:g} % of the range: the model has more than one gait there, and the "
            "answer depends on which one the search followed; it is no smooth optimum")
