"""A measured gait from an OpenSim motion (``.mot``) or storage (``.sto``) file of gait2392/2354.

Coordinates and their signs in OpenSim: pelvis_tilt about the lab's z axis (posterior tilt positive
when the subject walks along +x, anterior along −x, by pelvis_rotation), hip_flexion_l/r (flexion
positive), knee_angle_l/r (flexion negative; ``knee_flexion_positive=yes`` for models such as
Rajagopal 2016's, whose knee flexion is positive). ``inDegrees`` says the unit; the events are
header keys or lines (``events.py``); ``periodic=yes`` says the rows are one period of a periodic
gait. gaitplan's own export (``solver/export/opensim_mot.py``) reads back exactly.
"""

from __future__ import annotations

import numpy as np

from ..export.opensim_mot import read_mot
from .events import NO_EVENTS, events_in
from .gait import Channel, MeasuredGait, check_not_radians, check_text_lines, knee_reads_negative, periodic

COORDINATES = {"pelvis_tilt": (Channel.pelvis_tilt, -1.0), "hip_flexion_l": (Channel.hip_flexion_left, 1.0),
               "knee_angle_l": (Channel.knee_flexion_left, -1.0), "hip_flexion_r": (Channel.hip_flexion_right, 1.0),
               "knee_angle_r": (Channel.knee_flexion_right, -1.0)}
"""gait2392 coordinate → (channel, sign to the clinical convention)."""


def read_mot_gait(text: str, name: str = ".mot") -> MeasuredGait:
    """ValueError ``file: …`` naming what is missing (angles, events, the unit)."""
    check_text_lines(text)
    try:
        mot = read_mot(text)
    except ValueError as e:
        raise ValueError(f"file: {e}") from None
    # OpenSim 4's states files name a coordinate by its path: /jointset/knee_r/knee_angle_r/value
    cols = {(c.split("/")[-2] if c.startswith("/") and c.endswith("/value") else c).lower(): i
            for i, c in enumerate(mot.columns)}
    if "time" not in cols:
        raise ValueError("file: no 'time' column")
    present = [c for c in COORDINATES if c in cols]
    if not present:
        raise ValueError(f"file: no angles: none of the gait2392 coordinates {', '.join(COORDINATES)} is a column")
    unit = mot.header.get("inDegrees", "").strip().lower()
    if unit not in ("yes", "no"):
        raise ValueError("file: the unit cannot be told: the header has no 'inDegrees=yes' or 'inDegrees=no'")
    scale = 1.0 if unit == "yes" else float(np.degrees(1.0))
    flexion_positive = mot.header.get("knee_flexion_positive", "").lower() == "yes"
    angles = {COORDINATES[c][0].value: (1.0 if flexion_positive and c.startswith("knee") else COORDINATES[c][1])
              * scale * mot.data[:, cols[c]] for c in present}
    check_not_radians(angles)
    note = ""
    if "pelvis_tilt" in present and "pelvis_rotation" in cols:
        # pelvis_tilt turns about the lab's z axis before pelvis_rotation turns the pelvis about its
        # vertical: walking along −x the same tilt is anterior, walking along ±z it is a list.
        turn = np.radians(scale * mot.data[:, cols["pelvis_rotation"]])
        heading = float(np.degrees(np.arctan2(np.nanmean(np.sin(turn)), np.nanmean(np.cos(turn)))))  # ±180° wraps
        if abs(heading) >= 135.0:
            angles[Channel.pelvis_tilt.value] = -angles[Channel.pelvis_tilt.value]
            note = f", walking along −x (pelvis_rotation {heading:.0f}°)"
        elif abs(heading) > 45.0:
            del angles[Channel.pelvis_tilt.value]
            present.remove("pelvis_tilt")
            note = (f", pelvis_tilt left out (pelvis_rotation {heading:.0f}°: the walk is along the lab's z axis, "
                    "where pelvis_tilt is the pelvis's list)")
    for c in ("knee_angle_l", "knee_angle_r"):
        if c in present and not flexion_positive and knee_reads_negative(angles[COORDINATES[c][0].value]):
            raise ValueError(
                f"file: {c} read as gait2392's (flexion negative) is a knee that never flexes in swing "
                f"(median {np.median(angles[COORDINATES[c][0].value]):.0f}°): if the model's knee_angle is "
                "flexion-positive (Rajagopal 2016, OpenCap), add the header line knee_flexion_positive=yes")
    events = events_in([f"{k}={v}" for k, v in mot.header.items()] + list(mot.lines))
    if not events:
        raise ValueError(f"file: {NO_EVENTS}")
    t = mot.data[:, cols["time"]]
    if mot.header.get("periodic", "").lower() == "yes":
        t, angles, events = periodic(t, angles, events)
    return MeasuredGait(t=t, angles=angles, events=events,
                        source=f"{name}: OpenSim storage, {', '.join(present)}, inDegrees={unit}{note}")
