"""A measured gait from a C3D file with Plug-in Gait model outputs, read with ezc3d.

Angles are the points ``LHipAngles``, ``LKneeAngles``, ``RHipAngles``, ``RKneeAngles`` and
``LPelvisAngles``/``RPelvisAngles`` (a subject prefix ``Name:`` is dropped); the x component is the
sagittal angle in Plug-in Gait's signs (flexion and anterior tilt positive), in the unit of
POINT:ANGLE_UNITS. Events come from the EVENT group (contexts Left/Right, labels Foot Strike/Foot
Off, or RHS/LTO-style labels; times in s from the first frame of the capture, so frame f (0-based)
is at f / rate). A sample with a residual of −1, or all three angles 0, is a gap. A file with
several subjects' outputs is read for the one its events name; no subject's name is kept. ezc3d runs in a child process
(``c3d_file.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .c3d_file import C3DContent, read_c3d_content
from .gait import Channel, Event, EventKind, MeasuredGait

POINTS = {"LHipAngles": Channel.hip_flexion_left, "LKneeAngles": Channel.knee_flexion_left,
          "RHipAngles": Channel.hip_flexion_right, "RKneeAngles": Channel.knee_flexion_right,
          "LPelvisAngles": Channel.pelvis_tilt, "RPelvisAngles": Channel.pelvis_tilt}
LABELS = {"foot strike": EventKind.foot_strike, "foot off": EventKind.foot_off,
          "heel strike": EventKind.foot_strike, "initial contact": EventKind.foot_strike,
          "foot contact": EventKind.foot_strike, "toe off": EventKind.foot_off}
"""Event labels (Vicon Nexus writes Foot Strike / Foot Off; other systems the older words)."""
SHORT = {"hs": EventKind.foot_strike, "fs": EventKind.foot_strike, "ic": EventKind.foot_strike,
         "to": EventKind.foot_off, "fo": EventKind.foot_off}
"""Visual3D-style labels that carry the side: RHS, LHS, RTO, LTO, RFS, LFO, RIC, …"""


def _event(context: str, label: str) -> tuple[str, EventKind] | None:
    """(side, kind) of a C3D event, from its context and label (which may carry the side, as in
    'Left Foot Strike' in context General), or None if it is no gait event."""
    if context in ("left", "right") and label in LABELS:
        return context, LABELS[label]
    side, _, rest = label.partition(" ")
    if side in ("left", "right") and rest in LABELS:
        return side, LABELS[rest]
    if len(label) == 3 and label[0] in "lr" and label[1:] in SHORT:
        return ("left" if label[0] == "l" else "right"), SHORT[label[1:]]
    return None


def _text(params: dict[str, Any], key: str) -> list[str]:
    v = params.get(key)
    return [str(x).strip() for x in v] if isinstance(v, list) else [str(v).strip()] if v is not None else []


def _event_times(times: Any, n: int) -> np.ndarray:
    """Seconds from EVENT:TIMES: 2 × n (minutes, seconds) as C3D declares it, or n seconds."""
    a = np.asarray(times, dtype=float)
    if a.ndim == 2 and a.shape[0] == 2 and a.shape[1] >= n:
        return np.round(60 * a[0, :n] + a[1, :n], 6)
    if a.ndim == 1 and a.size == n:
        return np.round(a, 6)
    if a.ndim == 1 and a.size == 2 * n:
        return np.round(60 * a[0::2] + a[1::2], 6)
    raise ValueError(f"file: EVENT:TIMES holds {a.size} numbers (shape {list(a.shape)}) for {n} events; "
                     "a C3D gives each event's minutes and seconds")


def _subject(prefixed: list[tuple[str, str]], event_subjects: list[str]) -> str:
    """The one subject whose Plug-in Gait outputs are read: the only one, or the one the events name."""
    subjects = sorted({pre for pre, lab in prefixed if lab in POINTS})
    if len(subjects) <= 1:
        return subjects[0] if subjects else ""
    named = {s for s in event_subjects if s} & set(subjects)
    if len(named) == 1:
        return named.pop()
    raise ValueError(f"file: the C3D holds the Plug-in Gait outputs of {len(subjects)} subjects and its events "
                     f"name {'none of them' if not named else 'several'}: export the child's trial alone")


def _point_labels(params: dict[str, Any]) -> list[tuple[str, str]]:
    """(subject prefix, label) of every point, POINT:LABELS2, LABELS3, … after the first 255; a
    Plug-in Gait output is named as in ``POINTS`` whatever its case."""
    more = sorted((k for k in params if k.startswith("POINT:LABELS") and k[12:].isdigit()), key=lambda k: int(k[12:]))
    canonical = {p.lower(): p for p in POINTS}
    out = []
    for lab in [x for k in ("POINT:LABELS", *more) for x in _text(params, k)]:
        pre, _, bare = lab.rpartition(":")
        out.append((pre.strip(), canonical.get(bare.strip().lower(), bare.strip())))
    return out


def _first_frame(c: C3DContent) -> int:
    """The capture's first frame (0-based): TRIAL:ACTUAL_START_FIELD (two 16-bit words, low first,
    1-based) where the file has it, as a trial past frame 65535 must; else the header's."""
    words = c.parameters.get("TRIAL:ACTUAL_START_FIELD")
    if isinstance(words, list) and len(words) == 2:
        low, high = (int(w) & 0xFFFF for w in words)
        if low or high:
            return low + (high << 16) - 1
    return c.first_frame


def _of_subject(rows: list[tuple[str, str, str, float]], subject: str) -> list[tuple[str, str, str, float]]:
    """The events (context, label, subject, time) of the subject whose angles are read, where
    EVENT:SUBJECTS names several (a parent walking beside the child, say)."""
    named = {r[2] for r in rows if r[2]}
    if len(named) <= 1:
        return rows
    if subject not in named:
        raise ValueError(f"file: the C3D's events belong to {len(named)} subjects, and the one whose angles are "
                         "read is not among them: export the child's trial alone")
    return [r for r in rows if r[2] in ("", subject)]


def read_c3d_gait(data: bytes, name: str = ".c3d") -> MeasuredGait:
    c = read_c3d_content(data)
    params = c.parameters
    prefixed = _point_labels(params)
    points = c.points
    rate = c.rate
    if not rate > 0:
        raise ValueError("file: the C3D has no point frame rate")
    if points.ndim != 3 or points.shape[0] < 3 or points.shape[1] < len(prefixed):
        raise ValueError(f"file: the C3D's points ({list(points.shape)}) do not match its {len(prefixed)} labels")
    contexts = [v.lower() for v in _text(params, "EVENT:CONTEXTS")]
    subject = _subject(prefixed, _text(params, "EVENT:SUBJECTS"))
    found = {lab: i for i, (pre, lab) in enumerate(prefixed) if lab in POINTS and pre == subject}
    if not found:
        raise ValueError(f"file: no angles: none of the Plug-in Gait outputs {', '.join(POINTS)} is a point")
    units = [u.lower() for u in _text(params, "POINT:ANGLE_UNITS")]
    if not units or units[0] not in ("deg", "rad", "degrees", "radians"):
        raise ValueError("file: the unit of the angles cannot be told: POINT:ANGLE_UNITS is missing "
                         f"or not deg/rad ({units[0] if units else 'missing'})")
    scale = 1.0 if units[0].startswith("deg") else float(np.degrees(1.0))
    residuals = c.residuals
    angles: dict[str, np.ndarray] = {}
    for lab, i in sorted(found.items()):
        ch = POINTS[lab]
        if ch in angles:  # LPelvisAngles and RPelvisAngles: the same pelvis, the left one first
            continue
        v = scale * points[0, i, :].astype(float)
        # a gap: a residual of −1 (the C3D convention for an invalid sample) or all three angles 0
        gap = np.all(points[:3, i, :] == 0.0, axis=0)
        if residuals is not None and residuals.shape[1:] == points.shape[1:]:
            gap |= residuals[0, i, :] < 0
        v[gap] = np.nan
        angles[ch.value] = v
    t = (_first_frame(c) + np.arange(points.shape[2])) / rate
    elabels = [v.lower() for v in _text(params, "EVENT:LABELS")]
    events = []
    if "EVENT:TIMES" in params and contexts:
        n = min(len(contexts), len(elabels))
        used = params.get("EVENT:USED")
        if isinstance(used, list) and len(used) == 1 and 0 <= int(used[0]) < n:
            n = int(used[0])  # entries past EVENT:USED are stale
        subjects = (_text(params, "EVENT:SUBJECTS") + [""] * n)[:n]
        rows = list(zip(contexts[:n], elabels[:n], subjects, _event_times(params["EVENT:TIMES"], n), strict=True))
        for ctx, lab, _, time in _of_subject(rows, subject):
            if (what := _event(ctx, lab)) is not None:
                events.append(Event(what[0], what[1], float(time)))
    if not events:
        raise ValueError("file: no events: the C3D's EVENT group has no Left/Right 'Foot Strike' or 'Foot Off'"
                         + (" (its events are in context General and their labels name no side)"
                            if contexts and set(contexts) == {"general"} else ""))
    # a subject's name may be the child's: it is neither kept nor shown
    who = "the subject the events name, " if len({pre for pre, lab in prefixed if lab in POINTS}) > 1 else ""
    return MeasuredGait(t=t, angles=angles, events=events,
                        source=f"{name}: C3D at {rate:g} Hz, {who}{', '.join(sorted(found))}, angles in {units[0]}")
