"""Lab exports a second review brought, each read right or refused naming the problem: the
contexts Left and Right swapped, a second subject's events, a trial past frame 65535, more than
255 points, upper-case labels, stale events past EVENT:USED, a .mot of a walk along −x or along
z, radians labelled degrees, tab-separated and trailing-separator CSVs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from solver.measured.gait import SIDES, Channel, Event, MeasuredGait
from solver.measured.read import read_gait

from .gait_files import synthetic, write_c3d, write_csv, write_mot


@pytest.fixture(scope="module")
def gait() -> MeasuredGait:
    return synthetic(cycles=4)


def _same_cycles(back: MeasuredGait, gait: MeasuredGait) -> None:
    got, want = back.cycles(), gait.cycles()
    for side in SIDES:
        assert got.stride_time_s[side] == pytest.approx(want.stride_time_s[side], abs=1e-3)
        assert got.stance_percent[side] == pytest.approx(want.stance_percent[side], abs=0.5)
        k = f"knee_flexion_{side}"
        assert np.max(np.abs(got.curves[k] - want.curves[k])) < 0.5


def _read(path: Path) -> MeasuredGait:
    return read_gait(path.read_bytes(), path.name)


def _swapped(gait: MeasuredGait) -> MeasuredGait:
    other = {"left": "right", "right": "left"}
    return MeasuredGait(t=gait.t.copy(), angles={k: v.copy() for k, v in gait.angles.items()},
                        events=[Event(other[e.side], e.kind, e.time) for e in gait.events])


def test_left_and_right_events_swapped_are_refused_in_every_format(gait, tmp_path):
    bad = synthetic(cycles=4)
    bad.events = [Event({"left": "right", "right": "left"}[e.side], e.kind, e.time) for e in gait.events]
    for path in (write_c3d(bad, tmp_path / "w.c3d"), write_mot(bad, tmp_path / "w.mot"),
                 write_csv(bad, tmp_path / "w.csv")):
        with pytest.raises(ValueError, match=r"events are probably the other side's \(contexts Left and Right"):
            _read(path)
    with pytest.raises(ValueError, match="more flexed at the left foot offs than at the left foot strikes"):
        _swapped(gait)


def test_a_crouch_with_little_hip_motion_is_not_taken_for_swapped_sides(gait):
    """A crouch whose hip stays flexed and moves 12° over the cycle: still more flexed at its strike."""
    crouch = {k: v.copy() for k, v in gait.angles.items()}
    for side in SIDES:
        crouch[f"hip_flexion_{side}"] = 40 + 0.3 * (gait.angles[f"hip_flexion_{side}"] - 5)
        crouch[f"knee_flexion_{side}"] = 45 + 0.3 * (gait.angles[f"knee_flexion_{side}"] - 35)
    MeasuredGait(t=gait.t, angles=crouch, events=list(gait.events)).cycles()


def test_another_subjects_events_are_left_out(gait, tmp_path):
    import ezc3d

    c = ezc3d.c3d(str(write_c3d(gait, tmp_path / "child.c3d", prefix="Child01:")))
    for side, when in (("Right", 1.9), ("Left", 2.4)):  # the parent walking beside the child
        c.add_event([0, when], context=side, label="Foot Strike", subject="Parent")
    c.write(str(tmp_path / "with-parent.c3d"))
    _same_cycles(_read(tmp_path / "with-parent.c3d"), gait)


def test_a_trial_past_frame_65535_starts_where_trial_actual_start_field_says(gait, tmp_path):
    import ezc3d

    path = write_c3d(gait, tmp_path / "late.c3d", first_frame=65599)  # events on the capture's clock
    c = ezc3d.c3d(str(path))
    assert c["header"]["points"]["first_frame"] != 65599  # the header's 16 bits cannot hold it
    c.add_parameter("TRIAL", "ACTUAL_START_FIELD", [65600 & 0xFFFF, 65600 >> 16])
    c.write(str(path))
    back = _read(path)
    assert back.t[0] == pytest.approx(65599 / 100)
    _same_cycles(back, gait)


def test_more_than_255_points_and_upper_case_labels(gait, tmp_path):
    import ezc3d

    c = ezc3d.c3d(str(write_c3d(gait, tmp_path / "w.c3d", prefix="")))
    labels = [f"*{i}" for i in range(260)] + [x.upper() for x in c["parameters"]["POINT"]["LABELS"]["value"]]
    pts = c["data"]["points"]
    markers = np.zeros((4, 260, pts.shape[2]))
    markers[:3], markers[3] = 100.0, 1.0
    c["parameters"]["POINT"]["LABELS"]["value"] = labels
    c["data"]["points"] = np.concatenate([markers, pts], axis=1)
    c["data"]["meta_points"] = {"residuals": np.zeros((1, len(labels), pts.shape[2])),
                                "camera_masks": np.zeros((7, len(labels), pts.shape[2]), dtype=bool)}
    c.write(str(tmp_path / "many.c3d"))
    assert "LABELS2" in ezc3d.c3d(str(tmp_path / "many.c3d"))["parameters"]["POINT"]
    _same_cycles(_read(tmp_path / "many.c3d"), gait)


def test_events_past_event_used_are_stale(gait, tmp_path):
    import ezc3d

    c = ezc3d.c3d(str(write_c3d(gait, tmp_path / "w.c3d")))
    ev = c["parameters"]["EVENT"]
    used = ev["USED"]["value"][0]
    c.add_parameter("EVENT", "CONTEXTS", [*ev["CONTEXTS"]["value"], "Left"])
    c.add_parameter("EVENT", "LABELS", [*ev["LABELS"]["value"], "Foot Strike"])
    c.add_parameter("EVENT", "SUBJECTS", [*ev["SUBJECTS"]["value"], "Child01"])
    times = np.asarray(ev["TIMES"]["value"])
    strike = next(e.time for e in gait.events if e.side == "left") + 37 / 100 - gait.t[0] + 0.25
    c.add_parameter("EVENT", "TIMES", np.hstack([times, [[0.0], [strike]]]))
    c.add_parameter("EVENT", "USED", [used])
    c.write(str(tmp_path / "stale.c3d"))
    _same_cycles(_read(tmp_path / "stale.c3d"), gait)


def _mot_heading(gait: MeasuredGait, path: Path, heading_deg: float) -> Path:
    """gait2392's pelvis_tilt for a walk with pelvis_rotation = heading: −anterior tilt along +x,
    +anterior along −x."""
    lines = write_mot(gait, path).read_text().splitlines()
    k = lines.index("endheader") + 1
    cols = lines[k].split("\t")
    i = cols.index("pelvis_tilt")
    flip = -1.0 if abs(heading_deg) > 135 else 1.0
    rows = []
    for row in lines[k + 1:]:
        v = row.split("\t")
        v[i] = f"{flip * float(v[i]):.8f}"
        rows.append("\t".join([*v, f"{heading_deg:.1f}"]))
    path.write_text("\n".join([*lines[:k], "\t".join([*cols, "pelvis_rotation"]), *rows]) + "\n")
    return path


def test_a_mot_of_a_walk_along_minus_x_keeps_the_pelvic_tilts_sign(gait, tmp_path):
    back = _read(_mot_heading(gait, tmp_path / "back.mot", 180.0))
    assert np.nanmax(np.abs(back.angles["pelvis_tilt"] - gait.angles["pelvis_tilt"])) < 1e-5
    assert "walking along −x" in back.source
    path = _mot_heading(gait, tmp_path / "wrap.mot", 180.0)  # the heading wobbling across ±180°: −178 and 178
    lines = path.read_text().splitlines()
    k = lines.index("endheader") + 2
    lines[k:] = [row.rsplit("\t", 1)[0] + ("\t-178.0" if i % 2 else "\t178.0") for i, row in enumerate(lines[k:])]
    path.write_text("\n".join(lines) + "\n")
    wrap = _read(path)
    assert np.nanmax(np.abs(wrap.angles["pelvis_tilt"] - gait.angles["pelvis_tilt"])) < 1e-5
    across = _read(_mot_heading(gait, tmp_path / "across.mot", -90.0))
    assert Channel.pelvis_tilt.value not in across.angles and "pelvis_tilt left out" in across.source
    _same_cycles(across, gait)


def test_radians_labelled_degrees_are_refused_saying_so(gait, tmp_path):
    path = write_mot(gait, tmp_path / "ik.mot", in_degrees="no")
    path.write_text(path.read_text().replace("inDegrees=no", "inDegrees=yes"))
    with pytest.raises(ValueError, match="as angles in radians do"):
        _read(path)


def test_tab_separated_and_trailing_separator_csvs(gait, tmp_path):
    text = write_csv(gait, tmp_path / "w.csv").read_text()
    rows = text.splitlines()
    tabbed = tmp_path / "tabs.csv"
    tabbed.write_text("\n".join(r if r.startswith("#") else r.replace(",", "\t") for r in rows) + "\n")
    _same_cycles(_read(tabbed), gait)
    excel = tmp_path / "excel.csv"
    excel.write_text("\r\n".join(r.replace(", ", "; ").replace(".", ",") if r.startswith("#")
                                 else r.replace(",", ";").replace(".", ",") + ";" for r in rows) + "\r\n")
    _same_cycles(_read(excel), gait)


@pytest.mark.parametrize("kept", [0.9, 0.5])
def test_a_c3d_file_cut_short_is_refused_with_the_frames_it_holds(tmp_path: Path, kept: float) -> None:
    """ezc3d reads a truncated C3D (an interrupted copy) as a shorter trial without a word; the
    file is refused, saying how many of its declared frames it holds."""
    full = write_c3d(synthetic(), tmp_path / "child.c3d")
    assert read_gait(full.read_bytes(), "child.c3d").t.size == 360
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(full.read_bytes()[:int(full.stat().st_size * kept)])
    with pytest.raises(ValueError, match=r"^file: not a readable C3D file \(it is cut short: it holds \d+ of the 360 "
                                         r"frames its header declares\)"):
        read_gait(cut.read_bytes(), "cut.c3d")
