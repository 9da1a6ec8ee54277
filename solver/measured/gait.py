"""A measured gait: sagittal angles over time and the gait events, in the clinical conventions.

Angles are in degrees with the signs of clinical gait analysis (Plug-in Gait, Baker 2013): hip
and knee flexion positive, pelvic tilt anterior positive. Events are initial contacts ("Foot
Strike") and foot offs per side, in seconds on the angles' clock. Each side's gait cycle runs
from one of its initial contacts to the next; curves are compared on that normalised cycle.
The readers (``mot.py``, ``angles_csv.py``, ``c3d.py``) produce this; ``model_cycles`` gives the same
for a solution of (7.32), so a model and a recording compare point by point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from ..clinical.normative import SpeedGroup, schwartz2008
from ..model.kinematics import positions_at
from ..model.parameters import SIDES
from ..model.state import Q
from ..ocp.solution import GaitSolution
from ..summaries import GaitCyclesSummary, MeasuredGaitSummary, Spatiotemporal


class Channel(StrEnum):
    """The sagittal angles a measured gait carries (degrees, clinical signs)."""

    pelvis_tilt = "pelvis_tilt"
    hip_flexion_left = "hip_flexion_left"
    knee_flexion_left = "knee_flexion_left"
    hip_flexion_right = "hip_flexion_right"
    knee_flexion_right = "knee_flexion_right"


CHANNEL_WORDS = {
    Channel.pelvis_tilt: "pelvic tilt (anterior +)",
    Channel.hip_flexion_left: "left hip flexion (+) / extension (−)",
    Channel.knee_flexion_left: "left knee flexion (+) / extension (−)",
    Channel.hip_flexion_right: "right hip flexion (+) / extension (−)",
    Channel.knee_flexion_right: "right knee flexion (+) / extension (−)",
}
REQUIRED = (Channel.hip_flexion_left, Channel.knee_flexion_left, Channel.hip_flexion_right, Channel.knee_flexion_right)
"""What a calibration compares: hip and knee of both sides (the pelvis is the model's trunk)."""
FITTED_CURVES = {"hip_left": Channel.hip_flexion_left, "knee_left": Channel.knee_flexion_left,
                 "hip_right": Channel.hip_flexion_right, "knee_right": Channel.knee_flexion_right}
"""Joint and side → channel: the curves compared on that side's own cycle."""

PELVIS_FORWARD_OF_TRUNK_DEG = schwartz2008().normal("pelvic_tilt_mean_deg", SpeedGroup.free).mean
"""δ: the anatomical pelvis (the lab's ASIS–PSIS frame) sits this much forward of the model's trunk
axis, the mean pelvic tilt of typically developing children at free speed (Schwartz 2008), on the
assumption that their trunk is upright. A lab measures the hip from that pelvis, so the lab's hip
flexion is φ_h + δ and its anterior pelvic tilt −φ_p + δ; the thigh's orientation in the room is
unchanged (docs/report.md)."""
_DELTA = PELVIS_FORWARD_OF_TRUNK_DEG
Q_OF_CHANNEL = {Channel.pelvis_tilt: (Q.PHI_P, -1.0, _DELTA), Channel.hip_flexion_left: (Q.HIP_L, 1.0, _DELTA),
                Channel.knee_flexion_left: (Q.KNEE_L, 1.0, 0.0), Channel.hip_flexion_right: (Q.HIP_R, 1.0, _DELTA),
                Channel.knee_flexion_right: (Q.KNEE_R, 1.0, 0.0)}
"""(index in q (7.15), sign, offset in degrees): φ_p > 0 leans the trunk backward, so anterior tilt
is −φ_p (+ δ for the pelvis); φ_h and φ_k are flexion (kinematics.py), the hip measured from the
pelvis (+ δ)."""


MAX_SAMPLES = 30_000
MAX_EVENTS = 2_000
"""What one recording may hold: every job of the patient keeps a copy of its latest gait."""
MAX_TEXT_LINES = MAX_SAMPLES + MAX_EVENTS + 1_000
"""Lines a text recording may have (its samples, event lines and a header): checked before it is
parsed, whose lists of strings and rows would take many times the file's size."""


def check_text_lines(text: str) -> None:
    """ValueError ``file: …`` for a text recording longer than any that ``MeasuredGait`` keeps."""
    n = (text.count("\n") + text.count("\r") - text.count("\r\n")
         + sum(text.count(c) for c in "\v\f\x1c\x1d\x1e\x85\u2028\u2029") + 1)  # as str.splitlines
    if n > MAX_TEXT_LINES:
        raise ValueError(f"file: {n} lines: a recording may hold at most {MAX_SAMPLES} samples (5 min at 100 Hz) "
                         f"and {MAX_EVENTS} events; crop it to the walking trials")
SWAPPED_SIDES_DEG = 5.0
"""How much more flexed a hip may be at its foot off than at its foot strike before its events
are taken for the other side's (MeasuredGait._check_sides): swapped, it is some 30° more flexed."""


class EventKind(StrEnum):
    foot_strike = "foot_strike"
    foot_off = "foot_off"


KIND_WORDS = {EventKind.foot_strike: "foot strike", EventKind.foot_off: "foot off"}
MIN_STRIDE_S = 0.25
"""No stride is shorter: two of one side's strikes (or offs) closer than this are one event twice."""
KNEE_PEAK_MIN_DEG = 5.0
"""Every walking knee flexes further than this in swing (its 98th percentile over a recording)."""


def check_not_radians(angles: dict[str, np.ndarray]) -> None:
    """ValueError where every angle stays within ±π: radians where the file's unit says degrees
    (a walking knee flexes some 60°)."""
    largest = max((float(np.nanmax(np.abs(v))) for v in angles.values() if np.any(np.isfinite(v))), default=0.0)
    if largest <= math.pi + 0.05:
        raise ValueError(f"file: every angle stays within ±{largest:.2f}°, as angles in radians do (a walking "
                         "knee flexes some 60°): the file's unit says degrees where its numbers are radians "
                         "(a .mot's inDegrees, a C3D's POINT:ANGLE_UNITS)")


def knee_reads_negative(flexion_deg: np.ndarray) -> bool:
    """Whether a knee's flexion over a recording (gaps ignored) is a file's negative flexion:
    it never flexes past ``KNEE_PEAK_MIN_DEG``, or it hyperextends further than it flexes (2nd
    and 98th percentiles) — a recurvatum knee hyperextends in stance but flexes more in swing."""
    v = flexion_deg[np.isfinite(flexion_deg)]
    if not len(v):
        return False
    low, peak = float(np.percentile(v, 2)), float(np.percentile(v, 98))
    return peak < KNEE_PEAK_MIN_DEG or -low > peak


@dataclass(frozen=True)
class Event:
    side: str
    kind: EventKind
    time: float

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ValueError(f"file: events: side must be left or right, got {self.side!r}")
        if not math.isfinite(self.time):
            raise ValueError(f"file: events: time must be finite, got {float(self.time)!r}")


@dataclass
class MeasuredGait:
    """Angles (degrees, clinical signs) at times ``t`` (s, increasing) and the gait events."""

    t: np.ndarray
    angles: dict[str, np.ndarray]
    events: list[Event]
    source: str = ""
    """The file's format and what was read from it, e.g. 'c3d: Plug-in Gait LHipAngles …'."""

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        if self.t.ndim != 1 or len(self.t) < 3:
            raise ValueError("file: no angles: need at least 3 samples of time")
        if not np.all(np.diff(self.t) > 0):
            raise ValueError("file: time must increase from row to row")
        if len(self.t) > MAX_SAMPLES or len(self.events) > MAX_EVENTS:
            raise ValueError(f"file: {len(self.t)} samples and {len(self.events)} events: a recording may hold at "
                             f"most {MAX_SAMPLES} samples (5 min at 100 Hz) and {MAX_EVENTS} events; crop it to the "
                             "walking trials")
        missing = [c.value for c in REQUIRED if c not in self.angles]
        if missing:
            raise ValueError(f"file: no angles for {', '.join(missing)}")
        for name, v in self.angles.items():
            Channel(name)
            self.angles[name] = np.asarray(v, dtype=float)
            if self.angles[name].shape != self.t.shape:
                raise ValueError(f"file: {name} has {self.angles[name].shape[0]} samples, time {len(self.t)}")
            finite = self.angles[name][np.isfinite(self.angles[name])]
            if np.any(np.abs(finite) > 180.0) or np.any(np.isinf(self.angles[name])):
                raise ValueError(f"file: {name} reaches {float(np.nanmax(np.abs(self.angles[name]))):.3g}°, "
                                 "beyond ±180°: not an angle in degrees")
        check_not_radians(self.angles)
        self.events = self._merged(self.events)
        self._check_knee_signs()
        self._check_events()
        for side in SIDES:
            if len(self.strikes(side)) < 2:
                raise ValueError(f"file: no events: need two {side} foot strikes (initial contacts) to "
                                 f"make a {side} gait cycle, found {len(self.strikes(side))}")
        c = self.cycles()  # raises if no complete cycle lies in the recording
        outside = self.outside()
        if 2 * len(outside) >= len(self.events):
            # Many events outside may be a window of a trial marked whole, or events on another clock:
            # on the right clock each side's knee peaks in swing, after its foot off.
            for side in SIDES:
                knee = c.curves[f"knee_flexion_{side}"]
                at = 100 * int(np.argmax(knee)) / (len(knee) - 1)
                if at < (c.stance_percent.get(side) or 50.0):
                    raise ValueError(f"file: events: {self._clock_words(outside)}; and the {side} knee peaks "
                                     f"at {at:.0f} % of its cycle, before its foot off")
        self._check_sides(c)

    def _merged(self, events: list[Event]) -> list[Event]:
        """One event where a file gives the same one twice within half a sample (Nexus's and
        Visual3D's labels for one strike, say); two that are further apart stay, for the checks."""
        half = self.half_sample
        out: list[Event] = []
        for e in sorted(events, key=lambda e: (e.side, e.kind, e.time)):
            if out and (out[-1].side, out[-1].kind) == (e.side, e.kind) and e.time - out[-1].time <= half:
                continue
            out.append(e)
        return out

    def _check_knee_signs(self) -> None:
        """``knee_reads_negative``: a file whose flexion is negative (the right-hand rule of some
        exports), not a child's gait — every walking knee flexes in swing, a recurvatum knee too."""
        for c in (Channel.knee_flexion_left, Channel.knee_flexion_right):
            if knee_reads_negative(v := self.angles[c]):
                low, peak = float(np.nanpercentile(v, 2)), float(np.nanpercentile(v, 98))
                raise ValueError(
                    f"file: {c.value} reads from {low:.0f}° to {peak:.0f}° over the recording, a knee that "
                    "hyperextends further than it flexes in swing: gaitplan reads knee flexion as positive "
                    "(Plug-in Gait's convention), and this file's is probably negative")

    def _check_sides(self, c: GaitCycles) -> None:
        """Each side's events are that side's: at its own foot strike the foot is ahead of the body
        and at its foot off behind it, so the hip is more flexed at the strike than at the foot off
        (by some 30° in typically developing children, and in crouch too). A side whose hip is
        clearly more flexed at its foot off has events that belong to the other side (a context
        Left/Right swapped in the lab's software)."""
        for side in SIDES:
            hip = self.angles[f"hip_flexion_{side}"]
            diffs = [float(np.interp(a, self.t, hip) - np.interp(o, self.t, hip))
                     for a, b in c.kept.get(side, []) for o in self.offs(side) if a < o < b]
            diffs = [d for d in diffs if math.isfinite(d)]
            if diffs and float(np.mean(diffs)) < -SWAPPED_SIDES_DEG:
                raise ValueError(
                    f"file: events: the {side} hip is {-float(np.mean(diffs)):.0f}° more flexed at the {side} "
                    f"foot offs than at the {side} foot strikes, where a walking hip is more flexed at its "
                    f"strike: the {side} events are probably the other side's (contexts Left and Right swapped)")

    def _check_events(self) -> None:
        """Events on the angles' clock, each side's strikes and offs a stride apart."""
        outside = self.outside()
        if self.events and len(outside) == len(self.events):
            raise ValueError(f"file: events: {self._clock_words(outside)}")
        for side in SIDES:
            for kind in EventKind:
                times = sorted(e.time for e in self.events if e.side == side and e.kind == kind)
                close = [(a, b) for a, b in zip(times[:-1], times[1:], strict=True) if b - a < MIN_STRIDE_S]
                if close:
                    a, b = close[0]
                    raise ValueError(
                        f"file: events: two {side} {KIND_WORDS[kind]}s {b - a:.3f} s apart (at {a:.3f} s and "
                        f"{b:.3f} s), closer than any stride ({MIN_STRIDE_S:g} s): one is a duplicate")

    def _clock_words(self, outside: list[Event]) -> str:
        return (f"{len(outside)} of {len(self.events)} events lie outside the recording "
                f"({self.t[0]:.3f}–{self.t[-1]:.3f} s): event times must be in seconds on the angles' clock "
                "(in a C3D, from the capture's first frame), not frame numbers or times from a trimmed start")

    @property
    def half_sample(self) -> float:
        """Half the shortest sample interval: how near two events, or an event and the recording's
        end, count as one time."""
        return 0.5 * float(np.min(np.diff(self.t)))

    def outside(self) -> list[Event]:
        """The events before the first sample or after the last (by more than half a sample)."""
        half = self.half_sample
        return [e for e in self.events if not self.t[0] - half <= e.time <= self.t[-1] + half]

    def strikes(self, side: str) -> list[float]:
        return sorted(e.time for e in self.events if e.side == side and e.kind == EventKind.foot_strike)

    def offs(self, side: str) -> list[float]:
        return sorted(e.time for e in self.events if e.side == side and e.kind == EventKind.foot_off)

    def cycles(self, n: int = 51) -> GaitCycles:
        """Each side's complete cycles, normalised to 0–100 % in ``n`` points and averaged: those
        inside the recording, with hip and knee present throughout, in which the other foot strikes
        once and the side's own foot comes off at most once; the pelvis is averaged over the cycles
        where it is present."""
        curves: dict[str, np.ndarray] = {}
        counts: dict[str, int] = {}
        stance: dict[str, float | None] = {}
        strides: dict[str, float] = {}
        steps: dict[tuple[float, float], str] = {}
        skipped = unordered = 0
        kept: dict[str, list[tuple[float, float]]] = {}
        phase = np.linspace(0.0, 1.0, n)
        # a strike on the first or last frame (float32 times in a C3D): np.interp repeats the edge sample
        half = self.half_sample
        dt = np.diff(self.t)
        jump = 1.5 * float(np.median(dt))
        for side in SIDES:
            other = "right" if side == "left" else "left"
            names = [c.value for c in REQUIRED if c.endswith(side)]
            optional = [Channel.pelvis_tilt.value] if side == "right" and Channel.pelvis_tilt in self.angles else []
            rows: dict[str, list[np.ndarray]] = {c: [] for c in names + optional}
            fractions, durations, why = [], [], []
            s = self.strikes(side)
            for a, b in zip(s[:-1], s[1:], strict=True):
                if a < self.t[0] - half or b > self.t[-1] + half:
                    why.append(f"{a:.3f}–{b:.3f} s is not inside the recording")
                    continue
                theirs = [c for c in self.strikes(other) if a < c < b]
                mine_off = [o for o in self.offs(side) if a < o < b]
                if len(theirs) != 1 or len(mine_off) > 1:
                    unordered += 1
                    why.append(f"{a:.3f}–{b:.3f} s holds {len(theirs)} {other} foot strikes"
                               + (f" and {len(mine_off)} {side} foot offs" if len(mine_off) > 1 else ""))
                    continue
                tt = a + phase * (b - a)
                sampled = {c: np.interp(tt, self.t, self.angles[c]) for c in names}
                inside = (self.t[1:] > a) & (self.t[:-1] < b)
                if any(not np.all(np.isfinite(v)) for v in sampled.values()) or np.any(dt[inside] > jump):
                    skipped += 1  # a gap in the recording: NaN samples, or rows missing
                    why.append(f"{a:.3f}–{b:.3f} s has a gap")
                    continue
                for c, v in sampled.items():
                    rows[c].append(v)
                for c in optional:
                    if np.all(np.isfinite(v := np.interp(tt, self.t, self.angles[c]))):
                        rows[c].append(v)
                durations.append(b - a)
                kept.setdefault(side, []).append((a, b))
                fractions += [(o - a) / (b - a) for o in mine_off]
                steps[(a, theirs[0])] = other
                steps[(theirs[0], b)] = side
            counts[side] = len(durations)
            if counts[side] == 0:
                outside = self.outside()
                raise ValueError(f"file: no complete {side} gait cycle (foot strike to foot strike, the {other} "
                                 f"foot striking once between) lies inside the recording with hip and knee "
                                 f"present" + (f": {'; '.join(why[:4])}" if why else "")
                                 + (f" ({self._clock_words(outside)})" if outside else ""))
            for c, r in rows.items():
                if r:
                    curves[c] = np.mean(r, axis=0)
            stance[side] = 100 * float(np.mean(fractions)) if fractions else None
            strides[side] = float(np.mean(durations))
        step_time: dict[str, float | None] = {}
        for side in SIDES:
            own = [b - a for (a, b), sd in steps.items() if sd == side]
            step_time[side] = float(np.mean(own)) if own else None
        return GaitCycles(curves=curves, cycles=counts, step_time_s=step_time, stride_time_s=strides,
                          stance_percent=stance, skipped=skipped, unordered=unordered, kept=kept)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form; a gap is null (JSON has no NaN, and Postgres refuses one)."""
        return {"t": self.t.tolist(),
                "angles": {k: [x if math.isfinite(x) else None for x in v.tolist()] for k, v in self.angles.items()},
                "events": [{"side": e.side, "kind": e.kind.value, "time": e.time} for e in self.events],
                "source": self.source}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MeasuredGait:
        return cls(t=np.asarray(d["t"]), angles={k: np.asarray(v, dtype=float) for k, v in d["angles"].items()},
                   events=[Event(e["side"], EventKind(e["kind"]), float(e["time"])) for e in d["events"]],
                   source=d.get("source", ""))

    def summary(self) -> MeasuredGaitSummary:
        c = self.cycles()
        return MeasuredGaitSummary(source=self.source, duration_s=round(float(self.t[-1] - self.t[0]), 4),
                                   samples=len(self.t), channels=sorted(self.angles), cycles=c.cycles,
                                   cycles_with_gaps_left_out=c.skipped,
                                   cycles_with_unordered_events_left_out=c.unordered, events=len(self.events),
                                   events_outside_recording=len(self.outside()),
                                   **c.spatiotemporal())


@dataclass
class GaitCycles:
    """Curves on each side's normalised cycle (0–100 %, ``n`` points) and the step timing."""

    curves: dict[str, np.ndarray]
    cycles: dict[str, int]
    step_time_s: dict[str, float | None]
    stride_time_s: dict[str, float]
    stance_percent: dict[str, float | None] = field(default_factory=dict)
    skipped: int = 0
    """Cycles left out because hip or knee had a gap in them."""
    unordered: int = 0
    """Cycles left out because the other foot did not strike exactly once in them (an event
    missing or mislabelled), or the side's own foot came off twice."""
    kept: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    """Per side, the (strike, next strike) times of the cycles averaged (a recording's; empty for a model's)."""

    def spatiotemporal(self) -> Spatiotemporal:
        def r(v: float | None) -> float | None:
            return None if v is None else round(v, 4)

        return Spatiotemporal(step_time_s={k: r(v) for k, v in self.step_time_s.items()},
                              stride_time_s={k: r(v) for k, v in self.stride_time_s.items()},
                              stance_percent={k: r(v) for k, v in self.stance_percent.items()})

    def summary(self) -> GaitCyclesSummary:
        n = len(next(iter(self.curves.values())))
        return GaitCyclesSummary(percent_of_cycle=[round(100 * i / (n - 1), 4) for i in range(n)],
                                 curves_deg={k: [round(float(x), 4) for x in v] for k, v in self.curves.items()},
                                 cycles=self.cycles, **self.spatiotemporal())


def periodic(t: np.ndarray, angles: dict[str, np.ndarray], events: list[Event]
             ) -> tuple[np.ndarray, dict[str, np.ndarray], list[Event]]:
    """A recording of exactly one period of a periodic gait (gaitplan's own export says so with
    ``periodic=yes``) made two periods long, so that each side has a complete cycle of its own."""
    period = float(t[-1] - t[0])
    t2 = np.concatenate([t, t[1:] + period])
    a2 = {k: np.concatenate([v, v[1:]]) for k, v in angles.items()}
    e2 = list(events) + [Event(e.side, e.kind, e.time + period) for e in events if e.time + period > t[-1] + 1e-9]
    return t2, a2, e2


def solution_angles(sol: GaitSolution, t: np.ndarray) -> dict[str, np.ndarray]:
    """The channels of a solution at times ``t`` in [0, T2] (cubic Hermite between the nodes),
    in degrees with clinical signs."""
    q = positions_at(sol, np.asarray(t, dtype=float))
    return {c.value: sign * np.degrees(q[:, i]) + offset for c, (i, sign, offset) in Q_OF_CHANNEL.items()}


def model_cycles(sol: GaitSolution, n: int = 51) -> GaitCycles:
    """The solution's curves on each side's own cycle: the right foot strikes at 0 and T2, the
    left at T1 (phase 1 is right stance, Section 7.2); the gait is periodic, so the left cycle
    wraps around T2. Foot off is at the other foot's strike (the impact of (4.7))."""
    phase = np.linspace(0.0, 1.0, n)
    T1, T2 = sol.T1, sol.T2
    right = solution_angles(sol, np.minimum(phase * T2, T2))
    left = solution_angles(sol, np.mod(T1 + phase * T2, T2))
    curves = {c: v for c, v in left.items() if c.endswith("left")}
    curves |= {c: v for c, v in right.items() if c.endswith("right") or c == Channel.pelvis_tilt}
    return GaitCycles(curves=curves, cycles={"left": 1, "right": 1},
                      step_time_s={"left": T1, "right": T2 - T1}, stride_time_s={"left": T2, "right": T2},
                      stance_percent={"right": 100 * T1 / T2, "left": 100 * (T2 - T1) / T2})


def solution_as_measured(sol: GaitSolution, cycles: int = 2, rate_hz: float = 100.0) -> MeasuredGait:
    """The solution as a recording: ``cycles`` repetitions of its periodic cycle sampled at
    ``rate_hz``, with its events (the synthetic truths of the tests and benchmarks)."""
    T1, T2 = sol.T1, sol.T2
    t = np.linspace(0.0, cycles * T2, round(cycles * T2 * rate_hz) + 1)
    angles = solution_angles(sol, np.mod(t, T2))
    events = []
    for k in range(cycles + 1):
        events += [Event("right", EventKind.foot_strike, k * T2)]
        if k < cycles:
            events += [Event("left", EventKind.foot_strike, k * T2 + T1),
                       Event("right", EventKind.foot_off, k * T2 + T1)]
        if k > 0:
            events += [Event("left", EventKind.foot_off, k * T2)]
    events = [e for e in events if e.time <= t[-1] + 1e-9]
    return MeasuredGait(t=t, angles=angles, events=events, source=f"gaitplan solution sampled at {rate_hz:g} Hz")
