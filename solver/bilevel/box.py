"""Box-shaped parameter sets: the uncertainty set Ω_p (6.15) and the admissible interventions I_p."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Box:
    """{p : lower_i ≤ p_i ≤ upper_i} (6.15), in the units of p (rad for the gait)."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.lower) == 0 or len(self.lower) != len(self.upper):
            raise ValueError(
                f"box: lower and upper need the same positive length, got {len(self.lower)} and {len(self.upper)}"
            )
        for i, (lo, hi) in enumerate(zip(self.lower, self.upper, strict=True)):
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"box[{i}]: bounds must be finite, got [{lo}, {hi}]")
            if lo > hi:
                raise ValueError(f"box[{i}]: lower bound {lo:g} above upper bound {hi:g} (inverted box)")

    @property
    def dim(self) -> int:
        return len(self.lower)

    @property
    def width(self) -> tuple[float, ...]:
        return tuple(hi - lo for lo, hi in zip(self.lower, self.upper, strict=True))

    def contains(self, p: tuple[float, ...] | list[float], tol: float = 1e-12) -> bool:
        return len(p) == self.dim and all(
            lo - tol <= v <= hi + tol for v, lo, hi in zip(p, self.lower, self.upper, strict=True)
        )

    def clip(self, p: tuple[float, ...] | list[float]) -> tuple[float, ...]:
        """p moved into the box; ValueError for a non-finite component (min and max would pass a NaN through)."""
        if not all(math.isfinite(v) for v in p):
            raise ValueError(f"p: every component must be finite, got {list(p)}")
        return tuple(min(max(v, lo), hi) for v, lo, hi in zip(p, self.lower, self.upper, strict=True))

    def centre(self) -> tuple[float, ...]:
        return tuple(0.5 * (lo + hi) for lo, hi in zip(self.lower, self.upper, strict=True))

    def corners(self) -> list[tuple[float, ...]]:
        """The 2^n vertices (the classical approach's scenarios)."""
        return [tuple(c) for c in itertools.product(*zip(self.lower, self.upper, strict=True))]

    def grid(self, points: int) -> list[tuple[float, ...]]:
        """``points`` per axis, in boustrophedon order so that each point neighbours the last."""
        if not isinstance(points, int) or points < 2:
            raise ValueError(f"grid: at least 2 points per axis, got {points!r}")
        axes = [
            [lo + (hi - lo) * k / (points - 1) for k in range(points)]
            for lo, hi in zip(self.lower, self.upper, strict=True)
        ]
        out: list[tuple[float, ...]] = [()]
        for axis in axes:
            nxt: list[tuple[float, ...]] = []
            for i, head in enumerate(out):
                nxt += [(*head, v) for v in (axis if i % 2 == 0 else axis[::-1])]
            out = nxt
        return out

    def map(self, f: Callable[[float], float]) -> Box:
        return Box(tuple(f(v) for v in self.lower), tuple(f(v) for v in self.upper))


def parse_box(text: str, field_name: str = "box") -> Box:
    """'LO:HI,LO:HI' → Box of those numbers; ValueError naming ``field_name`` otherwise."""
    lower, upper = [], []
    for i, part in enumerate(text.split(",")):
        try:
            lo_s, hi_s = part.split(":")
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise ValueError(f"{field_name}[{i}]: expected LO:HI, got {part!r}") from None
        lower.append(lo)
        upper.append(hi)
    try:
        return Box(tuple(lower), tuple(upper))
    except ValueError as e:
        raise ValueError(f"{field_name}: {e}") from None


def parse_box_deg(text: str, field_name: str = "box_deg") -> Box:
    """'LO:HI,LO:HI' in degrees → Box in rad; ValueError naming ``field_name`` otherwise."""
    return parse_box(text, field_name).map(math.radians)
