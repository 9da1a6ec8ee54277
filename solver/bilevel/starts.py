"""The upper level's starts (Section 6.4's multi-start): which points a search starts from, and
how the answers of its starts join into one, in one process or over a fanned-out job's parts."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .box import Box
from .solved_points import SolvedPoints

AGREE_TOL = 1e-3
"""Starts agree when each ends within this (relative) of the best value."""


def join_starts(values: list[float], succeeded: list[bool], maximise: bool,
                tol: float = AGREE_TOL) -> tuple[int, bool]:
    """The join of a multi-start search, in one process (``search``) or over a fanned-out job's
    parts (worker/fanout.py): the index of the best start, among those that succeeded if any did,
    and whether the starts agree, every one having succeeded within ``tol`` (relative) of the best."""
    if not values:
        raise ValueError("starts: no start to join")
    chosen = [i for i, ok in enumerate(succeeded) if ok] or list(range(len(values)))
    best = (max if maximise else min)(chosen, key=lambda i: values[i])
    scale = max(abs(values[best]), 1e-12)
    return best, all(succeeded) and all(abs(values[i] - values[best]) <= tol * scale for i in chosen)


Starts = int | str | list[tuple[float, ...]]

STARTS_WORDS = ("a count K from 1 to 2 + 2^d (the plan, the box's 2^d corners and its centre, for d parameters), "
                "'corners', 'centre' or 'grid:K' (K ≥ 2 points per axis, K^d ≤ 1000)")
"""What ``starts`` may be, as errors say it."""


MAX_COUNT = 1000
"""The most starts a count or a grid may ask for before the box is known (``StartSet.count`` holds a
count to the box's points, and a grid's K^d to this)."""


def _is_count(text: str) -> bool:
    """ASCII digits (``str.isdigit`` also takes '²', which ``int`` refuses)."""
    return text.isascii() and text.isdecimal()


@dataclass(frozen=True)
class StartSet:
    """A parsed ``starts``: the first ``k`` of (p_nom, the corners, the centre) for a count, the
    named set, a K-per-axis grid, or explicit points."""

    kind: Literal["count", "corners", "centre", "grid", "points"]
    k: int
    """The count, the grid's K, or the number of explicit points."""

    @classmethod
    def parse(cls, starts: Starts) -> StartSet:
        """ValueError naming 'starts' if malformed."""
        if isinstance(starts, list):
            return cls("points", len(starts))
        if isinstance(starts, int) or (isinstance(starts, str) and _is_count(starts)):
            if not 1 <= int(starts) <= MAX_COUNT:
                raise ValueError(f"starts: must be 1 to {MAX_COUNT}, got {starts}")
            return cls("count", int(starts))
        if starts == "corners":
            return cls("corners", 0)
        if starts == "centre":
            return cls("centre", 0)
        if (isinstance(starts, str) and starts.startswith("grid:") and _is_count(starts[5:])
                and 2 <= int(starts[5:]) <= MAX_COUNT):
            return cls("grid", int(starts[5:]))
        raise ValueError(f"starts: expected {STARTS_WORDS}, got {starts!r}")

    def count(self, dim: int) -> int:
        """How many starts in a ``dim``-dimensional box, at most (before duplicates are dropped);
        ValueError naming 'starts' for a count larger than the box has points to start from."""
        if self.kind == "grid" and self.k**dim > MAX_COUNT:
            raise ValueError(f"starts: grid:{self.k} over {dim} parameter{'s' if dim != 1 else ''} is {self.k}^{dim} "
                             f"starts; at most {MAX_COUNT}")
        if self.kind == "count" and self.k > 2 + 2**dim:
            raise ValueError(f"starts: {self.k} asked, but a box of {dim} parameter{'s' if dim != 1 else ''} has "
                             f"{2 + 2**dim} points to start from (the plan, its {2**dim} corners and its centre): "
                             "ask for fewer, or for 'grid:K'")
        return {"count": self.k, "corners": 1 + 2**dim, "centre": 2, "grid": 1 + self.k**dim,
                "points": self.k}[self.kind]


def n_starts(dim: int, starts: Starts) -> int:
    """How many starts ``starts`` asks for in a ``dim``-dimensional box, at most, without
    building them; ValueError naming 'starts' if malformed."""
    return StartSet.parse(starts).count(dim)


def start_points(box: Box, nominal: tuple[float, ...], starts: Starts) -> list[tuple[float, ...]]:
    """The starts of the multi-start search (``StartSet``); p_nom always comes first. A list
    gives the points themselves (a worker running one start of a fanned-out search)."""
    spec = StartSet.parse(starts)
    if isinstance(starts, list):
        pts = [tuple(float(v) for v in p) for p in starts]
        if not pts or not all(box.contains(p) for p in pts):
            raise ValueError("starts: explicit start points must be non-empty and lie in the box")
        return pts
    if spec.kind == "grid":
        pool = [nominal, *box.grid(spec.k)]
    elif spec.kind == "corners":
        pool = [nominal, *box.corners()]
    elif spec.kind == "centre":
        pool = [nominal, box.centre()]
    else:
        pool = [nominal, *box.corners(), box.centre()]
    out: list[tuple[float, ...]] = []
    for p in pool:
        if not any(SolvedPoints.chebyshev(p, q) < 1e-12 for q in out):
            out.append(tuple(p))
    return out[:spec.count(box.dim)]
