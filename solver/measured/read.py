"""A measured gait from an uploaded file, by its extension: .mot/.sto, .csv or .c3d."""

from __future__ import annotations

from pathlib import PurePath

from .angles_csv import read_csv_gait
from .c3d import read_c3d_gait
from .gait import MeasuredGait
from .mot import read_mot_gait

FORMATS = {".mot": "OpenSim motion", ".sto": "OpenSim storage", ".csv": "CSV of sagittal angles",
           ".c3d": "C3D with Plug-in Gait outputs"}


def read_gait(data: bytes, filename: str, name: str | None = None) -> MeasuredGait:
    """ValueError ``file: …`` (or ``filename: …``) saying what is missing. ``name``: what the gait's
    ``source`` calls the file (default its name; the service's, which may name the child, is not kept)."""
    ext = PurePath(filename).suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"filename: its extension is none of {', '.join(f'{k} ({v})' for k, v in FORMATS.items())}"
                         " (the name itself is neither kept nor repeated)")
    name = PurePath(filename).name[:100] if name is None else name
    if ext == ".c3d":
        return read_c3d_gait(data, name)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        # Windows lab software writes names in its code page (cp1252)
        try:
            text = data.decode("cp1252")
        except UnicodeDecodeError:
            text = "\0"
    if "\0" in text:
        raise ValueError(f"file: a {ext} file is text (UTF-8 or Windows-1252); this one is not")
    return read_csv_gait(text, name) if ext == ".csv" else read_mot_gait(text, name)


def read_gait_file(path: str) -> MeasuredGait:
    """The CLI's ``--gait FILE``."""
    try:
        with open(path, "rb") as f:
            return read_gait(f.read(), path)
    except FileNotFoundError:
        raise ValueError(f"--gait: no such file {path!r}") from None
