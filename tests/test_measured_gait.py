"""The clinic's data without a solve: a patient from the physical exam (children's anthropometry),
and measured gaits read from C3D (written here with ezc3d), OpenSim .mot and CSV, with their
events and each side's normalised cycle; bad files name what is missing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from solver.calibration.fit import check_fit, fit_box
from solver.measured.gait import Channel, EventKind, MeasuredGait
from solver.measured.read import read_gait
from solver.model.anthropometry import (
    ANKLE_HEIGHT,
    JENSEN_PERCENT,
    LEG_LENGTH,
    THIGH_LENGTH,
    leg_mass_fractions,
    patient_from_exam,
)
from solver.model.exam import Exam
from solver.problems.gait7 import thesis_patient

from .gait_files import synthetic, write_c3d, write_csv, write_mot


def exam(**kw):
    base = {"age_years": 9.0, "body_mass_kg": 28.5, "height_m": 1.32,
            "knee_flexion_contracture_deg": {"left": 15.0, "right": 5.0}}
    return Exam.parse(base | kw)


def total_mass(m):
    return sum(s.mass for s in m.segments().values())


@settings(max_examples=60, deadline=None)
@given(age=st.floats(2, 80), mass=st.floats(8, 150), height=st.floats(0.7, 2.1),
       left=st.floats(-10, 60), right=st.floats(-10, 60))
def test_an_exam_built_model_weighs_the_body_mass_and_has_its_contractures(age, mass, height, left, right):
    m = patient_from_exam(exam(age_years=age, body_mass_kg=mass, height_m=height,
                               knee_flexion_contracture_deg={"left": left, "right": right}))
    assert total_mass(m) == pytest.approx(mass, rel=1e-12)
    leg = (THIGH_LENGTH + LEG_LENGTH + ANKLE_HEIGHT) * height
    assert m.thigh_left.length + m.shank_left.length == pytest.approx(leg)
    assert math.degrees(m.knee_left.lower) == pytest.approx(left)
    assert math.degrees(m.knee_right.lower) == pytest.approx(right)
    assert m.thigh_left == m.thigh_right and m.hip_left.passive is False


def test_measured_lengths_and_stride_replace_the_proportions():
    m = patient_from_exam(exam(thigh_length_m=0.30, shank_length_m=0.36, stride_length_m=0.74))
    assert (m.thigh_left.length, m.shank_right.length, m.gait.x_end) == (0.30, 0.36, 0.74)
    default = patient_from_exam(exam())
    leg = default.thigh_left.length + default.shank_left.length
    assert default.gait.x_end == pytest.approx(0.9 * leg / 0.856)  # the thesis's stride per leg length


def test_children_carry_more_of_their_mass_in_head_and_trunk():
    """Jensen's tabulated ages exactly; interpolated between them; 6-year values below; adult
    Dempster (Winter 2009) from 18 — the thesis's adult proportions."""
    for age, pct in JENSEN_PERCENT.items():
        if age < 18:
            assert leg_mass_fractions(age) == pytest.approx((pct[5] / 100, (pct[6] + pct[7]) / 100))
    assert leg_mass_fractions(3.0) == leg_mass_fractions(6.0)
    assert leg_mass_fractions(9.0) == pytest.approx(((8.5 + 11.0) / 200, (6.5 + 7.4) / 200))
    assert leg_mass_fractions(40.0) == (0.100, 0.061)
    six, adult = patient_from_exam(exam(age_years=6.0)), patient_from_exam(exam(age_years=30.0))
    assert six.upper_body.mass / 28.5 == pytest.approx(0.70) and adult.upper_body.mass / 28.5 == pytest.approx(0.678)


@pytest.mark.parametrize("change, field", [
    ({"age_years": 1.0}, "age_years"), ({"body_mass_kg": "28"}, "body_mass_kg"),
    ({"knee_flexion_contracture_deg": {"left": 10.0}}, "knee_flexion_contracture_deg.right"),
    ({"gmfcs": "VI"}, "gmfcs"), ({"topography": "hemi"}, "topography"), ({"first_name": "Ann"}, "first_name"),
    ({"height_m": float("nan")}, "height_m"),
])
def test_a_bad_exam_names_its_field(change, field):
    with pytest.raises(ValueError, match=rf"^{field.replace('.', '[.]')}: "):
        exam(**change)


# -- measured gaits -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gait():
    return synthetic()


def _same(a: MeasuredGait, b: MeasuredGait, tol: float) -> None:
    ca, cb = a.cycles(), b.cycles()
    assert ca.cycles == cb.cycles
    for k in ca.curves:
        assert np.max(np.abs(ca.curves[k] - cb.curves[k])) < tol, k
    for side in ("left", "right"):
        assert ca.step_time_s[side] == pytest.approx(cb.step_time_s[side], abs=1e-5)
        assert ca.stance_percent[side] == pytest.approx(cb.stance_percent[side], abs=1e-3)


def test_cycles_steps_and_stance_of_a_recording(gait):
    c = gait.cycles()
    assert c.cycles == {"left": 2, "right": 3}
    assert c.step_time_s["left"] == pytest.approx(0.52 * 1.1) and c.step_time_s["right"] == pytest.approx(0.48 * 1.1)
    assert c.stance_percent == {"left": pytest.approx(60.0), "right": pytest.approx(60.0)}
    # each side on its own cycle: the left curve is the right one (same shape, own initial contact)
    assert np.max(np.abs(c.curves["knee_flexion_left"] - c.curves["knee_flexion_right"])) < 0.5


@pytest.mark.parametrize("fmt", ["c3d", "c3d-rad", "mot", "mot-rad", "csv", "csv-rad"])
def test_every_format_reads_back_the_same_gait(gait, tmp_path, fmt):
    kind, _, rad = fmt.partition("-")
    path = tmp_path / f"walk.{kind}"
    if kind == "c3d":
        write_c3d(gait, path, units="rad" if rad else "deg")
    elif kind == "mot":
        write_mot(gait, path, in_degrees="no" if rad else "yes")
    else:
        write_csv(gait, path, unit="rad" if rad else "deg")
    back = read_gait(path.read_bytes(), path.name)
    assert set(back.angles) == set(gait.angles)
    assert {(e.side, e.kind) for e in back.events} == {(e.side, e.kind) for e in gait.events}
    _same(back, gait, 1e-3 if kind == "c3d" else 1e-5)  # C3D stores float32


def test_c3d_events_count_from_the_captures_first_frame(gait, tmp_path):
    """A trial cut from frame 500 of the capture: its events are at ≥ 5 s, the angles' clock too."""
    back = read_gait(write_c3d(gait, tmp_path / "cut.c3d", first_frame=500).read_bytes(), "cut.c3d")
    assert back.t[0] == pytest.approx(5.0) and min(e.time for e in back.events) >= 5.0
    _same(back, gait, 1e-3)


@pytest.mark.parametrize("fmt, breakage, words", [
    ("c3d", {"units": None}, "unit of the angles cannot be told"),
    ("c3d", {"events": False}, "no events"),
    ("c3d", {"angles": False}, "no angles"),
    ("mot", {"in_degrees": None}, "unit cannot be told"),
    ("mot", {"events": False}, "no events"),
    ("csv", {"unit": "degrees"}, "cannot be told"),
    ("csv", {"events": False}, "no events"),
])
def test_a_bad_file_says_what_is_missing(gait, tmp_path, fmt, breakage, words):
    path = tmp_path / f"bad.{fmt}"
    {"c3d": write_c3d, "mot": write_mot, "csv": write_csv}[fmt](gait, path, **breakage)
    with pytest.raises(ValueError, match=f"^file: .*{words}"):
        read_gait(path.read_bytes(), path.name)


@pytest.mark.parametrize("fmt", ["csv", "mot"])
def test_a_text_recording_longer_than_any_kept_is_refused_before_it_is_parsed(fmt):
    """A 50 MB upload of short rows would be millions of lists in memory: its lines are counted first."""
    import resource

    from solver.measured.gait import MAX_SAMPLES, MAX_TEXT_LINES

    rows = "0,1\n" if fmt == "csv" else "0\t1\n"
    header = "time_s,knee_flexion_left_deg\n" if fmt == "csv" else "endheader\ntime\tknee_angle_l\n"
    data = (header + rows * (12_000_000 // len(rows))).encode()  # 12 MB, 3 million rows
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(ValueError, match=f"^file: .* lines: a recording may hold at most {MAX_SAMPLES} samples"):
        read_gait(data, f"long.{fmt}")
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 100, grown_mb
    assert MAX_TEXT_LINES > MAX_SAMPLES  # a recording at the limit still reads


def test_other_bad_uploads(gait, tmp_path):
    with pytest.raises(ValueError, match="^filename: .*none of .mot"):
        read_gait(b"x", "walk.xlsx")
    with pytest.raises(ValueError, match="^file: not a readable C3D"):
        read_gait(b"\x00" * 600, "walk.c3d")
    with pytest.raises(ValueError, match="^file: .*text"):
        read_gait(b"\xff\xfe\x00\xd8", "walk.csv")
    one_side = MeasuredGait.to_dict(gait)
    strikes = [e for e in one_side["events"] if e["side"] == "left" and e["kind"] == "foot_strike"]
    one_side["events"] = [e for e in one_side["events"] if e not in strikes[1:]]
    with pytest.raises(ValueError, match="^file: no events: need two left foot strikes"):
        MeasuredGait.from_dict(one_side)
    no_knee = MeasuredGait.to_dict(gait)
    del no_knee["angles"][Channel.knee_flexion_right.value]
    with pytest.raises(ValueError, match="^file: no angles for knee_flexion_right"):
        MeasuredGait.from_dict(no_knee)
    outside = MeasuredGait.to_dict(gait)
    outside["events"] = [{"side": s, "kind": EventKind.foot_strike.value, "time": t}
                         for s in ("left", "right") for t in (50.0, 51.0)]
    with pytest.raises(ValueError, match="^file: events: 4 of 4 events lie outside the recording"):
        MeasuredGait.from_dict(outside)


def test_a_c3d_gap_leaves_its_cycle_out_and_says_so(gait, tmp_path):
    """Frames 150–160 written as 0, 0, 0 (Nexus's gap): the right cycle holding them is left out."""
    back = read_gait(write_c3d(gait, tmp_path / "gap.c3d", gap=(150, 160)).read_bytes(), "gap.c3d")
    c = back.cycles()
    assert c.cycles["right"] == 2 and c.skipped >= 1 and back.summary()["cycles_with_gaps_left_out"] >= 1
    assert np.max(np.abs(c.curves["knee_flexion_right"] - gait.cycles().curves["knee_flexion_right"])) < 1e-3


def test_visual3d_event_labels_and_older_event_words(gait, tmp_path):
    back = read_gait(write_c3d(gait, tmp_path / "v3d.c3d", visual3d=True).read_bytes(), "v3d.c3d")
    assert {(e.side, e.kind) for e in back.events} == {(e.side, e.kind) for e in gait.events}
    text = write_csv(gait, tmp_path / "w.csv").read_text()
    text = text.replace("Foot Strike", "Heel Strike").replace("Foot Off", "Toe Off")
    assert read_gait(text.encode(), "w.csv").cycles().cycles == gait.cycles().cycles


def test_a_flexion_positive_knee_in_a_mot_is_refused_unless_the_header_says_so(gait, tmp_path):
    """Rajagopal 2016 / OpenCap write knee flexion positive: read as gait2392's it is a knee
    hyperextended all cycle long, which is refused; knee_flexion_positive=yes reads it."""
    text = write_mot(gait, tmp_path / "w.mot").read_text()
    lines = text.splitlines()
    head = lines.index("endheader")
    cols = lines[head + 1].split("\t")
    knees = [i for i, c in enumerate(cols) if c.startswith("knee_angle")]
    rows = [[float(v) for v in ln.split("\t")] for ln in lines[head + 2:]]
    for r in rows:
        for i in knees:
            r[i] = -r[i]
    flipped = "\n".join(lines[: head + 2] + ["\t".join(f"{v:.8f}" for v in r) for r in rows])
    with pytest.raises(ValueError, match="^file: knee_angle_l .*knee_flexion_positive=yes"):
        read_gait(flipped.encode(), "w.mot")
    ok = flipped.replace("endheader", "knee_flexion_positive=yes\nendheader")
    _same(read_gait(ok.encode(), "w.mot"), gait, 1e-5)


def test_the_json_form_round_trips(gait):
    back = MeasuredGait.from_dict(gait.to_dict())
    _same(back, gait, 1e-12)
    assert back.summary() == gait.summary()


def test_what_a_calibration_may_fit():
    m = thesis_patient()
    assert check_fit(m, ["knee_left_lower", "x_end"]) == ("knee_left_lower", "x_end")
    for bad, words in ((["knee_left_tau_max"], "cannot be chosen here"), (["hip_left_lower"], "passive"),
                       ([], "at least one"), (["x_end", "x_end"], "distinct")):
        with pytest.raises(ValueError, match=f"^fit: .*{words}"):
            check_fit(m, bad)
    box = fit_box(m.with_parameters(("knee_left_lower", "knee_right_upper", "x_end")))
    assert math.degrees(box.lower[0]) == pytest.approx(-10.0) and math.degrees(box.upper[0]) == pytest.approx(60.0)
    assert math.degrees(box.lower[1]) == pytest.approx(60.0) and box.lower[2] == 0.3 and box.upper[2] == 1.8
