"""A measured gait from a CSV of sagittal angles.

Columns (a header row, comma-separated, or semicolon- or tab-separated with decimal commas or points;
order free):
``time_s`` and any of ``pelvis_tilt``, ``hip_flexion_left``, ``knee_flexion_left``,
``hip_flexion_right``, ``knee_flexion_right`` with the unit as suffix (``_deg`` or ``_rad``), in
the clinical convention (flexion and anterior pelvic tilt positive). Hip and knee of both sides
are required. Events are comment lines before the header: ``# Right Foot Strike: 0.00, 1.04``,
``# Left Foot Off: 0.62`` (``events.py``).
"""

from __future__ import annotations

import csv
import io

import numpy as np

from .events import NO_EVENTS, events_in
from .gait import Channel, MeasuredGait, check_text_lines

COLUMNS_DOC = "time_s, then " + ", ".join(f"{c.value}_deg" for c in Channel) + " (or _rad)"


def read_csv_gait(text: str, name: str = ".csv") -> MeasuredGait:
    check_text_lines(text)
    lines = text.splitlines()
    comments = [line for line in lines if line.lstrip().startswith("#")]
    body = [line for line in lines if line.strip() and not line.lstrip().startswith("#")]
    if not body:
        raise ValueError(f"file: no angles: expected a header row ({COLUMNS_DOC}) and rows of numbers")
    # a spreadsheet's semicolon- or tab-separated export, whose numbers may carry a decimal comma
    delimiter = "\t" if "\t" in body[0] else ";" if ";" in body[0] and "," not in body[0] else ","
    not_commas = delimiter != ","
    rows = list(csv.reader(io.StringIO("\n".join(body)), delimiter=delimiter))
    if rows[0] and not rows[0][-1].strip() and all(len(r) == len(rows[0]) and not r[-1].strip() for r in rows):
        rows = [r[:-1] for r in rows]  # a spreadsheet's trailing separator on every row
    head = [h.strip().lower() for h in rows[0]]
    if "time_s" not in head:
        raise ValueError(f"file: no 'time_s' column (columns: {COLUMNS_DOC})")
    twice = sorted({h for h in head if head.count(h) > 1})
    if twice:
        raise ValueError(f"file: column {twice[0]!r} appears {head.count(twice[0])} times")
    for k, r in enumerate(rows[1:], start=2):
        if len(r) != len(head):
            raise ValueError(f"file: row {k} holds {len(r)} values, the header {len(head)} columns")
    try:
        data = np.array([[float(v.replace(",", ".") if not_commas else v) if v.strip() else np.nan for v in r]
                         for r in rows[1:]], dtype=float)
    except ValueError as e:
        raise ValueError(f"file: a row holds something other than numbers ({e})") from None
    if data.ndim != 2 or data.shape[0] < 3 or data.shape[1] != len(head):
        raise ValueError(f"file: no angles: need at least 3 rows of {len(head)} numbers")
    angles = {}
    for i, h in enumerate(head):
        if h == "time_s":
            continue
        base, _, unit = h.rpartition("_")
        if base not in {c.value for c in Channel}:
            if h in {c.value for c in Channel}:
                raise ValueError(f"file: the unit of column {h!r} cannot be told: name it {h}_deg or {h}_rad")
            raise ValueError(f"file: unknown column {h!r} (columns: {COLUMNS_DOC})")
        if unit not in ("deg", "rad"):
            raise ValueError(f"file: the unit of column {h!r} cannot be told: end it in _deg or _rad")
        angles[base] = data[:, i] * (1.0 if unit == "deg" else float(np.degrees(1.0)))
    # a file not separated by commas writes a decimal comma where its numbers have one
    events = events_in(comments, decimal_comma=not_commas and any("," in v for r in rows[1:] for v in r))
    if not events:
        raise ValueError(f"file: {NO_EVENTS}")
    return MeasuredGait(t=data[:, head.index("time_s")], angles=angles, events=events,
                        source=f"{name}: CSV, {', '.join(sorted(angles))}")
