"""The clinical measures a report judges, declared once: their words, unit, which direction is
better, the smallest change that counts and where that threshold comes from, and the normal value.

A change smaller than the threshold is "unchanged". Thresholds are a published minimal clinically
important difference where one exists (GPS, Baker 2012), else the measurement error of gait
analysis (McGinley 2009: 5°) for angles, else half the normative SD (a distribution-based
threshold, Norman, Sloan & Wyrwich 2003) for event timings.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from scipy.interpolate import CubicSpline

from .cycle import SideCycle
from .gait_profile import GPS_MCID_DEG, GaitProfile
from .normative import Normal, NormativeSet, SpeedGroup
from .spatiotemporal import Spatiotemporal

KINEMATIC_ERROR_DEG = 5.0
"""McGinley et al. 2009 (Gait Posture 29:360–369): errors above 5° in gait kinematics may mislead."""
SPEED_CHANGE_M_S = 0.1
"""A substantial change of gait speed (Perera et al. 2006, J Am Geriatr Soc 54:743–749; measured
in older adults: no anchor-based value for children with CP is used here)."""


class Better(StrEnum):
    higher = "higher"
    less = "lower"
    """Not named ``lower``: a member of that name would hide ``str.lower`` of every member."""
    toward_normal = "closer to normal"


class Change(StrEnum):
    improves = "improves"
    unchanged = "unchanged"
    worsens = "worsens"
    moves_past_normal = "moves past normal"
    """Changes by more than the threshold, across the normal mean, and ends at least half as far
    from it on the other side, beyond its 1 SD, and not farther by the threshold (nearer than half,
    or within 1 SD: improves; farther by the threshold: worsens)."""


@dataclass(frozen=True)
class Measure:
    name: str
    words: str
    unit: str
    better: Better
    threshold: float
    threshold_source: str
    normal_key: str | None
    """Key in the normative set (``NormativeSet.normal``), or None."""
    per_side: bool


def _ms(name: str, words: str, unit: str, better: Better, threshold: float, source: str,
        normal_key: str | None = None, per_side: bool = True) -> Measure:
    return Measure(name, words, unit, better, threshold, source, normal_key, per_side)


ANGLE = f"{KINEMATIC_ERROR_DEG:g}° (angle measurement error, McGinley 2009)"
MEASURES: tuple[Measure, ...] = (
    _ms("walking_speed", "walking speed (cadence × the prescribed stride)", "m/s", Better.higher, SPEED_CHANGE_M_S,
        f"{SPEED_CHANGE_M_S:g} m/s (Perera 2006, adults)", per_side=False),
    _ms("gps", "hip–knee GPS (sagittal; 4 of the 9 GVS of a lab's GPS, not comparable with it)", "°",
        Better.less, GPS_MCID_DEG, f"{GPS_MCID_DEG:g}° (full-GPS MCID, Baker 2012)",
        per_side=False),
    _ms("gvs_knee", "knee flexion GVS", "°", Better.less, KINEMATIC_ERROR_DEG, ANGLE),
    _ms("gvs_hip", "hip flexion GVS", "°", Better.less, KINEMATIC_ERROR_DEG, ANGLE),
    _ms("knee_flexion_at_initial_contact", "knee flexion at initial contact", "°", Better.toward_normal,
        KINEMATIC_ERROR_DEG, ANGLE, "knee_flexion_at_initial_contact_deg"),
    _ms("knee_flexion_minimum_stance", "minimum knee flexion in stance", "°", Better.toward_normal,
        KINEMATIC_ERROR_DEG, ANGLE, "knee_flexion_minimum_stance_deg"),
    _ms("knee_flexion_peak_swing", "peak knee flexion in swing", "°", Better.toward_normal, KINEMATIC_ERROR_DEG,
        ANGLE, "knee_flexion_peak_swing_deg"),
    _ms("knee_range_of_motion", "knee range of motion over the cycle", "°", Better.toward_normal,
        KINEMATIC_ERROR_DEG, ANGLE, "knee_range_of_motion_deg"),
    _ms("hip_flexion_at_initial_contact", "hip flexion at initial contact", "°", Better.toward_normal,
        KINEMATIC_ERROR_DEG, ANGLE, "hip_flexion_at_initial_contact_deg"),
    _ms("hip_flexion_minimum", "minimum hip flexion (peak extension)", "°", Better.toward_normal,
        KINEMATIC_ERROR_DEG, ANGLE, "hip_flexion_minimum_deg"),
)
BY_NAME = {m.name: m for m in MEASURES}


FOOT_OFF_UNKNOWN_PERCENT = 60.0
"""Where stance is taken to end on a cycle without its foot off (the normal children's ≈ 60 %)."""


def _foot_off(c: SideCycle) -> float:
    return c.foot_off_percent if c.foot_off_percent is not None else FOOT_OFF_UNKNOWN_PERCENT


def _stance(c: SideCycle) -> np.ndarray:
    fo = _foot_off(c)
    return np.linspace(0.0, 100.0, len(c.curves["knee_flexion"])) <= fo


def _stance_minimum(c: SideCycle, curve: str) -> float:
    """The curve's least value in stance, foot off itself included (it falls between two samples of
    the 2 % grid, and a knee that extends to foot off has its minimum there)."""
    y = c.curves[curve]
    fo = _foot_off(c)
    at_off = float(np.interp(fo, np.linspace(0.0, 100.0, len(y)), y))
    return min(float(np.min(y[_stance(c)])), at_off)


def knee_peak_swing(c: SideCycle) -> tuple[float, float]:
    """(peak knee flexion in swing and its time in % of the cycle): the peak of initial and mid
    swing — the first two thirds of swing, Perry 1992 — so that a bump in terminal swing is not
    taken for it; where the knee still flexes at the end of mid swing (a delayed peak), the
    largest flexion of the whole swing, as Schwartz 2008's maximum in swing. Between the samples:
    the cubic spline through them (``_spline_max``)."""
    k = c.curves["knee_flexion"]
    fo = _foot_off(c)
    fo = fo if math.isfinite(fo) else FOOT_OFF_UNKNOWN_PERCENT
    pct = np.linspace(0.0, 100.0, len(k))
    spline = CubicSpline(pct, k) if np.all(np.isfinite(k)) else None  # None: a curve with a gap
    if fo >= 100.0:
        return _spline_max(pct, k, spline, 0.0, 100.0)
    mid = fo + (100.0 - fo) * 2 / 3
    peak, at = _spline_max(pct, k, spline, fo, mid)
    end = mid if spline is not None else float(pct[pct <= mid + 1e-9][-1])  # a gap: the last sample
    if at >= end - 1e-9 and _rising(pct, k, spline, at):
        return _spline_max(pct, k, spline, fo, 100.0)
    return peak, at


def _spline_max(pct: np.ndarray, y: np.ndarray, spline: CubicSpline | None, lo: float,
                hi: float) -> tuple[float, float]:
    """(value, time) of the largest of the local maxima inside (lo, hi) of the cubic spline through
    the samples and its value at hi; at lo only where it has no local maximum inside (a knee that
    extends all through swing). The flexion between samples, not the 2 % grid's, and continuous in
    the samples (a parabola through the three highest jumped as the highest sample changed), so
    that the peak (and its derivative, ocp/sensitivity.py) moves smoothly with the gait; a knee
    still extending from stance at foot off (lo) has its peak in swing where it flexes again.
    Without a spline (a gap), the largest sample in the window."""
    if spline is None:
        inside = np.flatnonzero((pct >= lo - 1e-9) & (pct <= hi + 1e-9) & np.isfinite(y))
        if not inside.size:
            return math.nan, math.nan
        j = int(inside[np.argmax(y[inside])])
        return float(y[j]), float(pct[j])
    roots = np.atleast_1d(spline.derivative().roots(extrapolate=False))
    peaks = [float(r) for r in roots if lo < r < hi and spline(r, 2) < 0]
    xs = np.array([*peaks, hi] if peaks else [lo, hi], dtype=float)
    v = spline(xs)
    j = int(np.argmax(v))
    return float(v[j]), float(xs[j])


def _rising(pct: np.ndarray, y: np.ndarray, spline: CubicSpline | None, at: float) -> bool:
    """Whether the curve still rises at ``at``: the spline's slope, or the next sample's (a gap)."""
    if spline is not None:
        return bool(spline(at, 1) > 0)
    i = int(np.searchsorted(pct, at - 1e-9))
    return i + 1 < len(y) and bool(y[i + 1] > y[i])


_SIDE_VALUES: dict[str, Callable[[SideCycle, GaitProfile], float]] = {
    "gvs_knee": lambda c, gp: gp.gvs_deg[f"knee_flexion_{c.side}"],
    "gvs_hip": lambda c, gp: gp.gvs_deg[f"hip_flexion_{c.side}"],
    "knee_flexion_at_initial_contact": lambda c, gp: float(c.curves["knee_flexion"][0]),
    "knee_flexion_minimum_stance": lambda c, gp: _stance_minimum(c, "knee_flexion"),
    "knee_flexion_peak_swing": lambda c, gp: knee_peak_swing(c)[0],
    "knee_range_of_motion": lambda c, gp: float(np.ptp(c.curves["knee_flexion"])),
    "hip_flexion_at_initial_contact": lambda c, gp: float(c.curves["hip_flexion"][0]),
    "hip_flexion_minimum": lambda c, gp: float(np.min(c.curves["hip_flexion"])),
}


@dataclass(frozen=True)
class Value:
    measure: Measure
    side: str | None
    value: float
    normal: Normal | None

    @property
    def key(self) -> str:
        return self.measure.name + (f"_{self.side}" if self.side else "")

    @property
    def beyond_2sd(self) -> bool:
        return self.normal is not None and abs(self.normal.z(self.value)) > 2.0


def normal_of(m: Measure, norms: NormativeSet, group: SpeedGroup) -> Normal | None:
    if m.normal_key == "knee_range_of_motion_deg":
        band = norms.band("knee_flexion", group)
        return Normal(float(np.ptp(band.mean)), float("nan"))
    return norms.normal(m.normal_key, group) if m.normal_key else None


def clinical_values(cycles: dict[str, SideCycle], profile: GaitProfile, norms: NormativeSet, group: SpeedGroup,
                    timing: Spatiotemporal | None = None) -> dict[str, Value]:
    """Every measure of ``MEASURES`` the gait has (walking speed needs ``timing``), by key."""
    out: dict[str, Value] = {}
    for m in MEASURES:
        if m.name == "walking_speed":
            if timing is not None:
                out[m.name] = Value(m, None, timing.speed_m_s, None)
        elif m.name == "gps":
            out[m.name] = Value(m, None, profile.gps_deg, None)
        else:
            for side, c in cycles.items():
                v = Value(m, side, _SIDE_VALUES[m.name](c, profile), normal_of(m, norms, group))
                out[v.key] = v
    return out


def change(today: Value, other: Value) -> Change:
    """Improves / unchanged / worsens against today, by the measure's direction and threshold; a
    measure best near normal that stays within the normal's ±1 SD is unchanged."""
    m = today.measure
    if abs(other.value - today.value) < m.threshold:
        return Change.unchanged
    if m.better == Better.toward_normal and today.normal is not None:
        before, after = today.value - today.normal.mean, other.value - today.normal.mean
        d = abs(before) - abs(after)
        # ... and ends outside the normal's ±1 SD: a value within it is normal, on either side of the mean
        within = math.isfinite(today.normal.sd) and abs(after) <= today.normal.sd
        if before * after < 0 and -d < m.threshold and abs(after) >= 0.5 * abs(before) and not within:
            return Change.moves_past_normal
        if within and abs(before) <= today.normal.sd:
            return Change.unchanged  # normal before and after
    else:
        d = (other.value - today.value) * (1 if m.better == Better.higher else -1)
    return Change.improves if d > 0 else Change.worsens
