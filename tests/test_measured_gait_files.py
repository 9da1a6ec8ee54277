"""Files real gait labs bring, and the mistakes in them: events missing, twice or on another
clock, knee flexion negative, two subjects in one C3D, a corrupt C3D, decimal commas, a gap in
the pelvis only. Each is read right or refused naming the problem, never averaged silently."""

from __future__ import annotations

import json

import numpy as np
import pytest

from solver.measured.gait import Channel, Event, EventKind, MeasuredGait
from solver.measured.read import read_gait

from .gait_files import synthetic, write_c3d, write_csv, write_mot


@pytest.fixture(scope="module")
def gait() -> MeasuredGait:
    return synthetic(cycles=4)


def _with_events(gait: MeasuredGait, events: list[Event]) -> MeasuredGait:
    return MeasuredGait(t=gait.t.copy(), angles={k: v.copy() for k, v in gait.angles.items()}, events=events)


def _strikes(gait: MeasuredGait, side: str) -> list[Event]:
    return [e for e in gait.events if e.side == side and e.kind == EventKind.foot_strike]


def test_a_missing_strike_leaves_the_cycles_around_it_out_and_says_so(gait):
    """Without the third right strike the right 'cycle' spans two strides and holds two left
    strikes, and the left cycle around it holds none: both are left out and counted, and the
    stride is that of the cycles kept."""
    dropped = _strikes(gait, "right")[2]
    g = _with_events(gait, [e for e in gait.events if e != dropped])
    c, truth = g.cycles(), gait.cycles()
    assert c.cycles["right"] == truth.cycles["right"] - 2 and c.cycles["left"] == truth.cycles["left"] - 1
    assert c.unordered == 2
    assert c.stride_time_s["right"] == pytest.approx(1.1)
    assert c.step_time_s["left"] == pytest.approx(truth.step_time_s["left"])
    assert np.max(np.abs(c.curves["knee_flexion_right"] - truth.curves["knee_flexion_right"])) < 1e-9
    assert g.summary()["cycles_with_unordered_events_left_out"] == 2


def test_every_cycle_out_of_order_is_refused_naming_the_times(gait):
    lefts = _strikes(gait, "left")
    with pytest.raises(ValueError, match=r"^file: no complete left gait cycle .*: 0.702–4.002 s holds 3 right "):
        _with_events(gait, [e for e in gait.events if e not in lefts[1:-1]])


def test_one_event_given_twice_at_one_time_is_one_event(gait):
    """Nexus's 'Foot Strike' and Visual3D's 'RHS' for the same strike, or a line's times unsorted."""
    s = _strikes(gait, "right")[1]
    twice = _with_events(gait, [*gait.events, Event("right", EventKind.foot_strike, s.time + 0.001)])
    assert len(twice.events) == len(gait.events) and twice.cycles().cycles == gait.cycles().cycles
    from solver.measured.events import parse_event_line

    assert [e.time for e in parse_event_line("Right Foot Strike: 1.04, 0.00") or []] == [0.0, 1.04]


@pytest.mark.parametrize("gap_s", [0.01, 0.2])
def test_an_event_twice_is_refused_naming_both_times(gait, gap_s):
    s = _strikes(gait, "right")[1]
    words = rf"^file: events: two right foot strikes {gap_s:.3f} s apart \(at {s.time:.3f} s"
    with pytest.raises(ValueError, match=words):
        _with_events(gait, [*gait.events, Event("right", EventKind.foot_strike, s.time + gap_s)])


def test_events_on_another_clock_are_refused(gait, tmp_path):
    """Frame numbers, or times counted from a trimmed start, as seconds."""
    text = write_csv(gait, tmp_path / "w.csv").read_text()
    frames = "\n".join(ln if not ln.startswith("#") else ln.split(":")[0] + ": " + ", ".join(
        str(round(float(v) * 100)) for v in ln.split(":")[1].split(",")) for ln in text.splitlines())
    with pytest.raises(ValueError, match=r"^file: events: \d+ of \d+ events lie outside the recording"):
        read_gait(frames.encode(), "w.csv")


@pytest.mark.parametrize("fmt", ["c3d", "csv"])
def test_knee_flexion_negative_is_refused_in_every_format(gait, tmp_path, fmt):
    flipped = _with_events(gait, list(gait.events))
    for c in (Channel.knee_flexion_left, Channel.knee_flexion_right):
        flipped.angles[c] = -flipped.angles[c]
    path = (write_c3d if fmt == "c3d" else write_csv)(flipped, tmp_path / f"neg.{fmt}")
    with pytest.raises(ValueError, match=r"^file: knee_flexion_left reads from -\d+° to -?\d+° .*probably negative"):
        read_gait(path.read_bytes(), path.name)


def test_decimal_commas_and_semicolons(gait, tmp_path):
    text = write_csv(gait, tmp_path / "w.csv").read_text()
    lines = [ln.replace(", ", "; ").replace(".", ",") if ln.startswith("#") else ln.replace(",", ";").replace(".", ",")
             for ln in text.splitlines()]
    back = read_gait("\n".join(lines).encode(), "w.csv")
    assert back.cycles().cycles == gait.cycles().cycles
    assert np.max(np.abs(back.angles["knee_flexion_left"] - gait.angles["knee_flexion_left"])) < 1e-6
    # a comma that is a decimal mark, with commas between the times too, cannot be told from them
    for times in ("0,13, 1,23, 2,33", "1,04"):
        bad = "\n".join(f"# Right Foot Strike: {times}" if ln.startswith("# Right Foot Strike") else ln
                        for ln in text.splitlines())
        with pytest.raises(ValueError, match="^file: the times of 'Right Foot Strike' .* look like decimal commas"):
            read_gait(bad.encode(), "w.csv")
    # a semicolon-separated file with decimal points: its event lines' commas separate times
    points = "\n".join(ln if ln.startswith("#") else ln.replace(",", ";") for ln in text.splitlines())
    assert read_gait(points.encode(), "w.csv").cycles().cycles == gait.cycles().cycles
    # the header-key form, unsorted, is sorted
    from solver.measured.events import parse_event_line

    assert [e.time for e in parse_event_line("right_foot_strike=1.04,0.00") or []] == [0.0, 1.04]


def test_a_pelvis_gap_keeps_the_cycles_and_a_gap_is_null_in_json(gait):
    g = _with_events(gait, list(gait.events))
    g.angles[Channel.pelvis_tilt][50:60] = np.nan
    g.angles[Channel.knee_flexion_left][300:305] = np.nan
    c = g.cycles()
    assert c.cycles["right"] == gait.cycles().cycles["right"] and c.cycles["left"] == gait.cycles().cycles["left"] - 1
    d = json.loads(json.dumps(g.to_dict(), allow_nan=False))
    assert d["angles"][Channel.pelvis_tilt][50] is None
    back = MeasuredGait.from_dict(d)
    assert np.isnan(back.angles[Channel.pelvis_tilt][55]) and back.cycles().cycles == c.cycles


def test_two_subjects_in_one_c3d_read_the_one_the_events_name(gait, tmp_path):
    import ezc3d

    child = write_c3d(gait, tmp_path / "child.c3d", prefix="Child:")
    parent = _with_events(gait, list(gait.events))
    for k in parent.angles:
        parent.angles[k] = parent.angles[k] + 40.0
    both = ezc3d.c3d(str(child))
    other = ezc3d.c3d(str(write_c3d(parent, tmp_path / "parent.c3d", prefix="Parent:")))
    labels = both["parameters"]["POINT"]["LABELS"]["value"] + other["parameters"]["POINT"]["LABELS"]["value"]
    both["parameters"]["POINT"]["LABELS"]["value"] = labels
    both["data"]["points"] = np.concatenate([both["data"]["points"], other["data"]["points"]], axis=1)
    both["data"]["meta_points"] = {"residuals": np.zeros((1, len(labels), len(gait.t))),
                                   "camera_masks": np.zeros((7, len(labels), len(gait.t)), dtype=bool)}
    both.write(str(tmp_path / "both.c3d"))
    back = read_gait((tmp_path / "both.c3d").read_bytes(), "both.c3d")
    assert "the subject the events name" in back.source and "Child" not in back.source  # a name is not kept
    assert np.max(np.abs(back.angles["knee_flexion_left"] - gait.angles["knee_flexion_left"])) < 1e-3
    nobody = ezc3d.c3d(str(tmp_path / "both.c3d"))
    subjects = nobody["parameters"]["EVENT"]["SUBJECTS"]
    subjects["value"] = [""] * len(subjects["value"])
    nobody.write(str(tmp_path / "nobody.c3d"))
    with pytest.raises(ValueError, match=r"^file: the C3D holds the Plug-in Gait outputs of 2 subjects and"):
        read_gait((tmp_path / "nobody.c3d").read_bytes(), "nobody.c3d")


def test_a_corrupt_c3d_is_refused_without_taking_the_reader_down(gait, tmp_path):
    """POINT:LABELS's dimensions set to 255 × 255: ezc3d alone crashes (SIGSEGV) or allocates
    without bound; the child process that parses it dies, the reader says so."""
    data = bytearray(write_c3d(gait, tmp_path / "w.c3d").read_bytes())
    i = data.find(b"LABELS")
    data[i + 8:i + 10] = b"\xff\xff"
    with pytest.raises(ValueError, match=r"^file: not a readable C3D file"):
        read_gait(bytes(data), "corrupt.c3d")


def test_other_writers_event_layouts(gait, tmp_path):
    import ezc3d

    path = write_c3d(gait, tmp_path / "w.c3d")
    c = ezc3d.c3d(str(path))
    ev = c["parameters"]["EVENT"]
    n = len(ev["CONTEXTS"]["value"])
    ev["LABELS"]["value"] = [f"{x} {lab}"
                             for x, lab in zip(ev["CONTEXTS"]["value"], ev["LABELS"]["value"], strict=True)]
    ev["CONTEXTS"]["value"] = ["General"] * n
    ev["TIMES"]["value"] = np.asarray(ev["TIMES"]["value"], dtype=float)[1]  # seconds only, one row
    c.write(str(tmp_path / "general.c3d"))
    back = read_gait((tmp_path / "general.c3d").read_bytes(), "general.c3d")
    assert sorted((e.side, e.kind, round(e.time, 3)) for e in back.events) == sorted(
        (e.side, e.kind, round(e.time + 37 / 100 - float(gait.t[0]), 3)) for e in gait.events)


def test_bad_rows_and_columns_and_values(gait, tmp_path):
    text = write_csv(gait, tmp_path / "w.csv").read_text().splitlines()
    head = next(i for i, ln in enumerate(text) if ln.startswith("time_s"))
    ragged = text[:head + 5] + [text[head + 5].rsplit(",", 1)[0]] + text[head + 6:]
    with pytest.raises(ValueError, match=r"^file: row 6 holds 5 values, the header 6 columns"):
        read_gait("\n".join(ragged).encode(), "w.csv")
    twice = text[:head] + [text[head].replace("pelvis_tilt_deg", "knee_flexion_left_deg")] + text[head + 1:]
    with pytest.raises(ValueError, match="^file: column 'knee_flexion_left_deg' appears 2 times"):
        read_gait("\n".join(twice).encode(), "w.csv")
    huge = _with_events(gait, list(gait.events))
    huge.angles[Channel.hip_flexion_right][:] = 1e308
    with pytest.raises(ValueError, match=r"^file: hip_flexion_right reaches 1e\+308°, beyond ±180°"):
        MeasuredGait(t=huge.t, angles=huge.angles, events=huge.events)


def test_opensim4_states_and_windows_names(gait, tmp_path):
    text = write_mot(gait, tmp_path / "w.mot").read_text()
    joints = {"pelvis_tilt": "ground_pelvis", "hip_flexion_l": "hip_l", "knee_angle_l": "knee_l",
              "hip_flexion_r": "hip_r", "knee_angle_r": "knee_r"}
    paths = {c: f"/jointset/{j}/{c}/value" for c, j in joints.items()}
    head, _, rows = text.partition("endheader\n")
    cols, _, body = rows.partition("\n")
    columns = "\t".join(paths.get(c, c) for c in cols.split("\t"))
    states = head.replace("trial", "Müller walk") + "endheader\n" + columns + "\n" + body
    back = read_gait(states.encode("cp1252"), "states.sto")
    assert np.max(np.abs(back.angles["knee_flexion_right"] - gait.angles["knee_flexion_right"])) < 1e-5


def test_legitimate_files_the_checks_must_not_refuse(gait):
    """A recurvatum knee (median below −5°, yet flexing to 30° in swing); strikes on the first and
    last frame to float32's precision; events marked over the whole capture while the angles are
    a window of it."""
    recurvatum = _with_events(gait, list(gait.events))
    for c in (Channel.knee_flexion_left, Channel.knee_flexion_right):
        k = recurvatum.angles[c]
        cut = np.percentile(k, 65)  # hyperextended for 65 % of the time, flexing to 30° in swing
        recurvatum.angles[c] = np.where(k > cut, 30 * (k - cut) / (k.max() - cut),
                                        -6.0 - 6 * (cut - k) / (cut - k.min()))
    assert np.median(recurvatum.angles[Channel.knee_flexion_left]) < -5
    MeasuredGait(t=recurvatum.t, angles=recurvatum.angles, events=recurvatum.events)
    # cropped strike to strike: the first and last right strikes 1 µs outside the samples
    s = _strikes(gait, "right")
    keep = (gait.t >= s[0].time - 1e-9) & (gait.t <= s[-1].time + 1e-9)
    cropped = MeasuredGait(t=gait.t[keep], angles={k: v[keep] for k, v in gait.angles.items()},
                           events=[e if e not in (s[0], s[-1]) else Event(e.side, e.kind, e.time + (
                               -1e-6 if e == s[0] else 1e-6)) for e in gait.events])
    assert cropped.cycles().cycles["right"] == len(s) - 1
    # a window of two strides with the whole capture's events
    window = (gait.t > s[1].time - 0.05) & (gait.t < s[3].time + 0.05)
    w = MeasuredGait(t=gait.t[window], angles={k: v[window] for k, v in gait.angles.items()}, events=gait.events)
    assert w.cycles().cycles["right"] == 2 and w.summary()["events_outside_recording"] > len(gait.events) // 3


def test_a_decimal_comma_file_with_one_time_per_event_line(gait, tmp_path):
    text = write_csv(gait, tmp_path / "w.csv").read_text().splitlines()
    lines = []
    for ln in text:
        if ln.startswith("#"):
            words, _, times = ln.partition(": ")
            lines += [f"{words}: {t.strip().replace('.', ',')}" for t in times.split(",")]
        else:
            lines.append(ln.replace(",", ";").replace(".", ","))
    back = read_gait("\n".join(lines).encode(), "w.csv")
    assert sorted(e.time for e in back.events) == pytest.approx(sorted(e.time for e in gait.events))
    assert back.cycles().stance_percent == pytest.approx(gait.cycles().stance_percent)


@pytest.mark.parametrize("stance, swing, negative", [
    (-15.0, 50.0, False), (-10.0, 18.0, False), (20.0, 60.0, False),  # recurvatum, stiff recurvatum, crouch
    (-15.0, 50.0, True), (20.0, 60.0, True), (0.0, 60.0, True),  # the same, their sign flipped
])
def test_the_knee_sign_rule_on_recurvatum_and_crouch(gait, stance, swing, negative):
    """A knee is read as flexion negative where it hyperextends further than it flexes: recurvatum
    hyperextends in stance but flexes more in swing."""
    from solver.measured.gait import knee_reads_negative

    ph = np.mod(gait.t, 1.1) / 1.1
    knee = np.where(ph < 0.6, stance, stance + (swing - stance) * np.sin(np.pi * (ph - 0.6) / 0.4))
    assert knee_reads_negative(-knee if negative else knee) == negative


def test_events_shifted_onto_another_clock_are_refused_by_the_knee_peak(gait):
    """Half of them outside and the rest shifted: the knee then peaks in 'stance', which no walking
    knee does; a window of a correctly marked trial passes (test above)."""
    shifted = [Event(e.side, e.kind, round(e.time + 2.9, 6)) for e in gait.events]  # 2.64 strides
    with pytest.raises(ValueError, match=r"^file: events: \d+ of \d+ events lie outside .* knee peaks at \d+ %"):
        _with_events(gait, shifted)


def test_rows_missing_from_a_recording_are_a_gap(gait):
    keep = np.ones(len(gait.t), bool)
    keep[180:240] = False  # 0.6 s of rows left out of one right cycle
    g = MeasuredGait(t=gait.t[keep], angles={k: v[keep] for k, v in gait.angles.items()}, events=gait.events)
    c, whole = g.cycles(), gait.cycles()  # the rows cut span two right cycles and one left
    assert c.skipped == 3 and c.cycles == {"left": whole.cycles["left"] - 1, "right": whole.cycles["right"] - 2}


def test_the_c3d_reader_tells_a_broken_install_and_a_busy_reader_from_a_bad_file(gait, tmp_path, monkeypatch):
    import sys

    from solver.measured import c3d_file

    data = write_c3d(gait, tmp_path / "w.c3d").read_bytes()
    monkeypatch.setattr(sys, "executable", "/bin/false")  # a child that dies before importing ezc3d
    with pytest.raises(RuntimeError, match="could not start"):
        c3d_file.read_c3d_content(data)
    monkeypatch.setattr(sys, "executable", str(tmp_path / "no-python"))
    with pytest.raises(RuntimeError, match="could not start"):
        c3d_file.read_c3d_content(data)
    monkeypatch.setattr(c3d_file, "WAIT_S", 0.05)
    held = [c3d_file._CHILDREN.acquire() for _ in range(c3d_file.MAX_CHILDREN)]
    try:
        with pytest.raises(c3d_file.C3DReaderBusy):
            c3d_file.read_c3d_content(data)
    finally:
        for _ in held:
            c3d_file._CHILDREN.release()


def test_the_upload_being_parsed_is_never_on_disk(gait, tmp_path, monkeypatch):
    """While the child parses (and so if the API process dies meanwhile) no copy of the upload, which
    names its subject, lies in the temporary directory: it lives in memory files only."""
    import subprocess
    import tempfile

    from solver.measured import c3d_file

    data = write_c3d(gait, tmp_path / "w.c3d").read_bytes()
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    seen: list[list[str]] = []
    real = subprocess.run

    def watched(*args, **kwargs):
        seen.append([str(p) for p in scratch.rglob("*")])
        return real(*args, **kwargs)

    monkeypatch.setattr(c3d_file.subprocess, "run", watched)
    content = c3d_file.read_c3d_content(data)
    assert content.points.shape[0] == 4 and content.rate > 0
    assert seen == [[]] and not list(scratch.iterdir())


def test_where_memory_files_are_refused_the_reader_uses_a_temporary_directory(gait, tmp_path, monkeypatch):
    """A sandbox that refuses memfd_create (ENOSYS) must not make every C3D upload a server error."""
    import os

    from solver.measured import c3d_file

    def refused(name: str, flags: int = 0) -> int:
        raise OSError(38, "Function not implemented")

    monkeypatch.setattr(os, "memfd_create", refused)
    data = write_c3d(gait, tmp_path / "w.c3d").read_bytes()
    assert c3d_file.read_c3d_content(data).points.shape[0] == 4
