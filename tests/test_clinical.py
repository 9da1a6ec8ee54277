"""The clinical measures of solver/clinical against the normative set and known curves (fast:
no solver; the measures of real solved gaits are checked in tests/test_reports.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.clinical.cycle import POINTS, SideCycle, measured_cycles
from solver.clinical.gait_profile import GPS_MCID_DEG, gait_profile
from solver.clinical.measures import BY_NAME, Change, Value, change, clinical_values, knee_peak_swing
from solver.clinical.normative import SpeedGroup, schwartz2008

from .gait_files import synthetic

N = schwartz2008()


def test_the_normative_set_is_schwartz_2008():
    assert "Schwartz" in N.source and "CC BY-SA" in N.licence
    assert list(N.percent_cycle) == list(range(0, 101, 2))
    for curve in ("trunk_tilt", "pelvic_tilt", "hip_flexion", "knee_flexion"):
        for g in SpeedGroup:
            b = N.band(curve, g)
            assert b.mean.shape == b.sd.shape == (POINTS,) and np.all(b.sd > 0)
    # The paper's numbers (free speed): peak swing knee flexion 60.5 ± 4.8°, foot off at 59 % of the cycle.
    pk = N.normal("knee_flexion_peak_swing_deg", SpeedGroup.free)
    assert (pk.mean, pk.sd, pk.n) == (pytest.approx(60.46, abs=0.01), pytest.approx(4.80, abs=0.01), 82)
    assert N.normal("foot_off_percent", SpeedGroup.free).mean == 59.0
    # The curves and the discrete measures agree: each group's mean knee curve peaks in swing near
    # the group's mean peak (a mean of peaks lies a little above the peak of the mean).
    for g in SpeedGroup:
        knee = N.band("knee_flexion", g).mean
        peak = N.normal("knee_flexion_peak_swing_deg", g).mean
        assert 0 <= peak - knee.max() < 7, g
        assert 60 <= N.percent_cycle[int(np.argmax(knee))] <= 80
    # Slower children stand longer and spend more of the cycle in double support.
    ds = [N.normal("double_support_percent", g).mean for g in SpeedGroup]
    assert ds == sorted(ds, reverse=True)


@pytest.mark.parametrize(("speed", "group"), [(0.1, "very_slow"), (0.30, "slow"), (0.42, "free"), (0.55, "fast"),
                                              (0.9, "very_fast")])
def test_the_speed_group_is_the_nearest_in_dimensionless_speed(speed, group):
    assert N.group_for(speed) == SpeedGroup(group)


def _normal_cycles(shift: dict[str, float] | None = None, group: SpeedGroup = SpeedGroup.free) -> dict[str, SideCycle]:
    shift = shift or {}
    fo = N.normal("foot_off_percent", group).mean
    return {side: SideCycle(side, {c: N.band(c, group).mean + shift.get(f"{c}_{side}", 0.0)
                                   for c in ("hip_flexion", "knee_flexion")}, fo, 10.0, 50.0, 1.0, 0.5)
            for side in ("left", "right")}


def test_gvs_and_gps_of_baker_2009():
    assert gait_profile(_normal_cycles(), N, SpeedGroup.free).gps_deg == pytest.approx(0.0, abs=1e-12)
    p = gait_profile(_normal_cycles({"knee_flexion_left": 5.0, "knee_flexion_right": -5.0}), N, SpeedGroup.free)
    assert p.gvs_deg == {"hip_flexion_left": pytest.approx(0), "knee_flexion_left": pytest.approx(5.0),
                         "hip_flexion_right": pytest.approx(0), "knee_flexion_right": pytest.approx(5.0)}
    assert p.gps_deg == pytest.approx(math.sqrt(50 / 4))
    # A stiff knee: half the normal excursion about the mean.
    cyc = _normal_cycles()
    k = N.band("knee_flexion", SpeedGroup.free).mean
    cyc["left"].curves["knee_flexion"] = k.mean() + 0.5 * (k - k.mean())
    stiff = gait_profile(cyc, N, SpeedGroup.free)
    assert stiff.gvs_deg["knee_flexion_left"] == pytest.approx(0.5 * float(np.std(k)), rel=1e-9)


def test_discrete_knee_and_hip_measures():
    cyc = _normal_cycles()
    vals = clinical_values(cyc, gait_profile(cyc, N, SpeedGroup.free), N, SpeedGroup.free)
    k = N.band("knee_flexion", SpeedGroup.free).mean
    assert vals["knee_flexion_at_initial_contact_left"].value == pytest.approx(k[0])
    assert vals["knee_range_of_motion_right"].value == pytest.approx(np.ptp(k))
    peak, when = knee_peak_swing(cyc["left"])
    assert k.max() <= peak <= k.max() + 0.1 and 60 <= when <= 80  # between two samples of the mean
    stance = N.percent_cycle <= 59.0
    assert vals["knee_flexion_minimum_stance_left"].value == pytest.approx(k[stance].min())
    # The normal mean curve lies within 2 SD of the paper's discrete normals.
    assert not any(v.beyond_2sd for v in vals.values())
    assert "walking_speed" not in vals  # no timing given: a measured gait's angles carry no speed


def test_a_knee_that_extends_until_foot_off_has_its_stance_minimum_there():
    """Foot off between two samples of the 2 % grid (37 %): the minimum is the knee at foot off,
    not at the last sample before it (36 %)."""
    import dataclasses

    pct = N.percent_cycle
    knee = np.where(pct <= 40.0, 30.0 - 0.25 * pct, 20.0 + 0.6 * (pct - 40.0))
    cyc = _normal_cycles()
    cyc["left"] = dataclasses.replace(cyc["left"], curves={**cyc["left"].curves, "knee_flexion": knee},
                                      foot_off_percent=37.0)
    vals = clinical_values(cyc, gait_profile(cyc, N, SpeedGroup.free), N, SpeedGroup.free)
    assert vals["knee_flexion_minimum_stance_left"].value == pytest.approx(30.0 - 0.25 * 37.0)


def test_a_delayed_swing_peak_is_the_largest_flexion_of_swing_not_the_edge_of_mid_swing():
    """A knee that still flexes at the end of mid swing peaks later (here at 94 %); a knee with
    its peak in mid swing keeps it, a terminal-swing bump beyond it notwithstanding."""
    import dataclasses

    pct = N.percent_cycle
    fo = 40.0
    delayed = np.where(pct <= fo, 25.0, 25.0 + 10.0 * np.sin(np.pi / 2 * (pct - fo) / (94.0 - fo)))
    cyc = _normal_cycles()
    late = dataclasses.replace(cyc["left"], curves={**cyc["left"].curves, "knee_flexion": delayed},
                               foot_off_percent=fo)
    peak, when = knee_peak_swing(late)
    assert peak == pytest.approx(35.0, abs=0.01) and when == pytest.approx(94.0, abs=0.1)
    bump = np.where(pct <= fo, 10.0, 10.0 + 40.0 * np.exp(-(((pct - 62.0) / 8.0) ** 2)))
    bump = bump + np.where(pct >= 90.0, 45.0 * np.exp(-(((pct - 95.0) / 3.0) ** 2)), 0.0)
    mid = dataclasses.replace(cyc["left"], curves={**cyc["left"].curves, "knee_flexion": bump}, foot_off_percent=fo)
    peak, when = knee_peak_swing(mid)
    assert when == pytest.approx(62.0, abs=0.1) and peak == pytest.approx(50.0, abs=0.1)


def test_the_swing_peak_lies_between_samples_and_slides_with_the_gait():
    """A peak at 63.3 % (between 62 and 64) is found there, within 0.1° of its height; as it slides
    by 0.1 % at a time its measured height stays within 0.1° (the 2 % grid's maximum fell by up
    to 0.5° and jumped back, and its derivative had the wrong sign — ocp/sensitivity.py); a skewed
    peak moves without a jump where its highest sample changes (a parabola through the three
    highest jumped by 1°)."""
    import dataclasses

    pct, cyc, fo = N.percent_cycle, _normal_cycles(), 40.0

    def peak(at: float) -> tuple[float, float]:
        knee = np.where(pct <= fo, 10.0, 10.0 + 50.0 * np.exp(-(((pct - at) / 9.0) ** 2)))
        return knee_peak_swing(dataclasses.replace(cyc["left"], curves={**cyc["left"].curves, "knee_flexion": knee},
                                                   foot_off_percent=fo))

    value, when = peak(63.3)
    assert value == pytest.approx(60.0, abs=0.1) and when == pytest.approx(63.3, abs=0.1)
    heights = [peak(at)[0] for at in np.arange(62.0, 66.0, 0.1)]
    assert max(heights) - min(heights) < 0.1

    def skewed(at: float) -> float:
        x = pct - at
        knee = np.where(pct <= fo, 10.0, 10.0 + 50.0 * np.exp(-np.where(x < 0, (x / 4.0) ** 2, (x / 14.0) ** 2)))
        return knee_peak_swing(dataclasses.replace(cyc["left"], curves={**cyc["left"].curves, "knee_flexion": knee},
                                                   foot_off_percent=fo))[0]

    slid = [skewed(at) for at in np.arange(62.0, 66.0, 0.02)]
    assert max(abs(b - a) for a, b in zip(slid, slid[1:], strict=False)) < 0.05


def test_a_bump_in_early_swing_is_not_the_peak_of_a_knee_still_flexing_at_the_end_of_mid_swing():
    """A 30° bump at 64 % and flexion on to 65° at 94 %: the delayed peak, not the bump; a knee that
    extends all through swing peaks at its foot off; a gap in the curve reads its samples."""
    import dataclasses

    pct, cyc, fo = N.percent_cycle, _normal_cycles(), 60.0

    def cycle(knee: np.ndarray) -> tuple[float, float]:
        return knee_peak_swing(dataclasses.replace(cyc["left"], curves={**cyc["left"].curves, "knee_flexion": knee},
                                                   foot_off_percent=fo))

    late = np.where(pct <= fo, 10.0, 10.0 + 20.0 * np.exp(-(((pct - 64.0) / 3.0) ** 2))
                    + 55.0 * np.exp(-(((pct - 94.0) / 12.0) ** 2)))
    peak, when = cycle(late)
    assert when == pytest.approx(94.0, abs=1.0) and peak == pytest.approx(late.max(), abs=0.5)
    extending = np.where(pct <= fo, 40.0, 40.0 - 0.5 * (pct - fo))
    assert cycle(extending) == pytest.approx((40.0, fo), abs=0.05)
    gap = late.copy()
    gap[5] = np.nan
    assert cycle(gap)[1] == pytest.approx(94.0, abs=2.0)


def test_a_stiff_knee_is_flagged_beyond_2_sd():
    cyc = _normal_cycles()
    k = cyc["right"].curves["knee_flexion"]
    cyc["right"].curves["knee_flexion"] = np.minimum(k, 15.0)  # swing peak 15° against ≈ 60°
    vals = clinical_values(cyc, gait_profile(cyc, N, SpeedGroup.free), N, SpeedGroup.free)
    assert vals["knee_flexion_peak_swing_right"].beyond_2sd and not vals["knee_flexion_peak_swing_left"].beyond_2sd


@pytest.mark.parametrize(("measure", "today", "other", "expected"), [
    ("walking_speed", 1.14, 0.85, Change.worsens),  # −0.29 m/s
    ("walking_speed", 1.14, 1.10, Change.unchanged),
    ("walking_speed", 0.80, 0.95, Change.improves),
    ("gps", 10.0, 10.0 - GPS_MCID_DEG - 0.1, Change.improves),
    ("gps", 10.0, 10.0 - GPS_MCID_DEG + 0.1, Change.unchanged),
    ("gps", 10.0, 12.0, Change.worsens),
    # Toward normal: 25° of knee flexion at initial contact (normal ≈ 6°) to 12° improves; to 20° is within 5°.
    ("knee_flexion_at_initial_contact", 25.0, 12.0, Change.improves),
    ("knee_flexion_at_initial_contact", 25.0, 20.5, Change.unchanged),
    ("knee_flexion_at_initial_contact", 8.0, -8.0, Change.worsens),  # hyperextension past normal
    ("knee_flexion_peak_swing", 15.0, 40.0, Change.improves),
    # Minimum hip flexion −1.8° → −12.6° (normal ≈ −6°): 10.8° of change, about as far from normal.
    ("hip_flexion_minimum", -1.8, -12.6, Change.moves_past_normal),
    # Knee flexion at initial contact 14° → 0° (normal ≈ 5-6°): across the mean, about as far; → 4°: nearer.
    ("knee_flexion_at_initial_contact", 14.0, -1.0, Change.moves_past_normal),
    ("knee_flexion_at_initial_contact", 12.0, 3.0, Change.improves),  # from beyond 1 SD to within it
    # Within the normal's 1 SD (5.6 ± 4.7°) before and after: normal both times, whichever is nearer the mean.
    ("knee_flexion_at_initial_contact", 10.0, 4.0, Change.unchanged),
    ("knee_flexion_at_initial_contact", 2.0, 9.0, Change.unchanged),
    ("knee_flexion_at_initial_contact", 25.0, -6.0, Change.moves_past_normal),  # 19.4° too flexed → 11.6° past
    # Minimum hip flexion 2.2° → −11.0° (normal −5.7 ± 6.5): across the mean, but it ends within 1 SD: normal
    ("hip_flexion_minimum", 2.2, -11.0, Change.improves),
])
def test_each_change_is_judged_by_its_direction_and_threshold(measure, today, other, expected):
    m = BY_NAME[measure]
    normal = N.normal(m.normal_key, SpeedGroup.free) if m.normal_key else None
    assert change(Value(m, None, today, normal), Value(m, None, other, normal)) == expected


def test_a_recordings_cycles_and_support_phases():
    cyc = measured_cycles(synthetic())
    # synthetic(): right contact at 0, left at 52 % of the stride, each foot leaves 60 % after its contact.
    r, left = cyc["right"], cyc["left"]
    assert r.foot_off_percent == pytest.approx(60) and r.opposite_foot_contact_percent == pytest.approx(52)
    assert r.opposite_foot_off_percent == pytest.approx(12)
    assert r.double_support_percent == pytest.approx(20) and r.single_support_percent == pytest.approx(40)
    assert left.opposite_foot_off_percent == pytest.approx(8) and left.double_support_percent == pytest.approx(20)
    assert left.step_time_s == pytest.approx(0.52 * 1.1) and r.stride_time_s == pytest.approx(1.1)
    assert set(r.curves) == {"hip_flexion", "knee_flexion", "pelvic_tilt"}
    assert all(len(v) == POINTS for v in r.curves.values())
    assert r.curves["pelvic_tilt"].mean() == pytest.approx(8.0, abs=0.1)
