"""Gait events written as text: ``Right Foot Strike: 0.00, 1.04`` or ``right_foot_strike=0,1.04``
(``Right Foot Strike: 0,00; 1,04`` where the comma is the decimal mark).

The words are those of C3D's EVENT group (context Left/Right, label Foot Strike/Foot Off); a
``.mot``/``.sto`` carries them as header keys (OpenSim keeps them as table metadata), a CSV as
comment lines.
"""

from __future__ import annotations

import re

from .gait import Event, EventKind

_LINE = re.compile(r"^\s*#?\s*(left|right)[ _](foot[ _]strike|foot[ _]off|heel[ _]strike|toe[ _]off|initial[ _]contact)"
                   r"\s*[:=]\s*(.*)$", re.IGNORECASE)


def parse_event_line(line: str, decimal_comma: bool = False) -> list[Event] | None:
    """The events of one line, or None if the line names none; ``decimal_comma``: the file writes
    numbers with a decimal comma (a semicolon-separated CSV), so a comma never separates times."""
    m = _LINE.match(line)
    if not m:
        return None
    side = m.group(1).lower()
    kind = EventKind.foot_off if "off" in m.group(2).lower() else EventKind.foot_strike
    values = m.group(3).strip()
    # '0,30; 1,04' (a decimal comma) where a semicolon separates the times; else commas do
    decimal_comma = decimal_comma or ";" in values
    out = []
    for v in re.split(r"[;\s]+" if decimal_comma else r"[,;\s]+", values):
        if not v:
            continue
        try:
            out.append(Event(side, kind, float(v.replace(",", ".") if decimal_comma else v)))
        except ValueError:
            raise ValueError(f"file: event time {v!r} of '{m.group(1)} {m.group(2)}' is not a number") from None
    tokens = [v for v in re.split(r"[,;\s]+", values) if v]
    # '1,04' or '0,13, 1,23': decimal commas where commas separate times (a token '04' is no time's
    # whole seconds; commas with and without a space play two roles); '1.04, 0.00' is merely unsorted
    mixed = re.search(r"\d,\d", values) and re.search(r",\s", values)  # commas in two roles
    if not decimal_comma and "," in values and "." not in values and (mixed or any(
            len(v) > 1 and v.startswith("0") for v in tokens)):
        raise ValueError(f"file: the times of '{m.group(1)} {m.group(2)}' ({values[:80]}) look like decimal "
                         "commas between commas: write decimal points, or separate the times with semicolons")
    return sorted(out, key=lambda e: e.time)


def events_in(lines: list[str] | tuple[str, ...], decimal_comma: bool = False) -> list[Event]:
    out: list[Event] = []
    for line in lines:
        out += parse_event_line(line, decimal_comma) or []
    return out


NO_EVENTS = ("no events: give each side's foot strikes (initial contacts), and their foot offs, as lines "
             "'Right Foot Strike: 0.00, 1.04' (or header keys right_foot_strike=0,1.04)")
