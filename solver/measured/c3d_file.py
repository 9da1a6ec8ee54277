"""What gaitplan reads of a C3D file, parsed by ezc3d in a child process bounded in memory and time.

ezc3d trusts a file's header and parameter sizes: a few flipped bytes make it allocate gigabytes
or crash with a segmentation fault, which in the service would take the API process (and every
request on it) down. The child (``python -m solver.measured.c3d_file IN OUT STARTED``) reads the
file and writes the points and parameters gaitplan uses to an ``.npz``; a child that crashes, runs
out of its address space (``MEMORY_BYTES``) or of time (``TIMEOUT_S``) after importing ezc3d (it
touches STARTED) is a file that is not a readable C3D, one that dies before is a broken install.
It inherits no secret of the service's environment; at most ``MAX_CHILDREN`` run at once. The
file and what the child writes live in anonymous memory files (Linux's memfd), which vanish with the
processes: an API process killed mid-parse leaves no copy of the upload on disk (a C3D names its
subject). Elsewhere they live in a temporary directory removed when the child returns.
"""

from __future__ import annotations

import io
import json
import os
import re
import resource
import struct
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

MEMORY_BYTES = 1 << 30
"""Address space of the child that parses: ezc3d and numpy take about 150 MB, a 50 MB upload's
points a few hundred more."""
TIMEOUT_S = 30.0
MAX_CHILDREN = 2
"""Children parsing at once per process (each may take ``MEMORY_BYTES``)."""
WAIT_S = 5.0
"""How long a further upload waits for a child before ``C3DReaderBusy``."""
_CHILDREN = threading.BoundedSemaphore(MAX_CHILDREN)
_ENV_KEPT = ("PATH", "PYTHONPATH", "HOME", "LANG", "LC_ALL", "TMPDIR", "VIRTUAL_ENV")

_PARAMETERS = (("POINT", "LABELS"), ("POINT", "ANGLE_UNITS"), ("EVENT", "CONTEXTS"), ("EVENT", "LABELS"),
               ("EVENT", "TIMES"), ("EVENT", "SUBJECTS"), ("EVENT", "USED"), ("TRIAL", "ACTUAL_START_FIELD"))
_MORE_LABELS = re.compile(r"LABELS\d+$")
"""POINT:LABELS2, LABELS3, …: the labels of points beyond the 255th."""


class C3DReaderBusy(RuntimeError):
    """Every child is reading a file: the caller answers 'try again' (HTTP 503)."""


@dataclass(frozen=True)
class C3DContent:
    """The parts of a C3D gaitplan uses (``c3d.py`` turns them into a measured gait)."""

    points: np.ndarray
    """4 × points × frames, as ezc3d gives them."""
    residuals: np.ndarray | None
    """1 × points × frames, or None where the file has none."""
    rate: float
    first_frame: int
    """0-based (ezc3d's)."""
    parameters: dict[str, Any]
    """``"GROUP:NAME"`` → its value (a list of strings or numbers) for the parameters of ``_PARAMETERS``
    the file has, and POINT:LABELS2, LABELS3, … in their order."""


def read_c3d_content(data: bytes) -> C3DContent:
    """ValueError ``file: not a readable C3D file (…)`` where ezc3d cannot read it within the
    limits; RuntimeError where the child could not start (a broken install, not a bad file)."""
    # A waiting upload holds one of the API's threads: past a short wait it is told to come back.
    if not _CHILDREN.acquire(timeout=WAIT_S):
        raise C3DReaderBusy(f"{MAX_CHILDREN} C3D files are being read; try again in a few seconds")
    try:
        return _read_in_child(data)
    finally:
        _CHILDREN.release()


class _Files:
    """The child's three files: the upload, its output and its started mark; each a path for the child
    and bytes for the parent to read back."""

    def __init__(self, data: bytes) -> None:
        self._fds: list[int] = []
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        try:
            for k in ("in", "out", "started"):
                self._fds.append(os.memfd_create(f"gaitplan-c3d-{k}"))
            view = memoryview(data)
            while view:
                view = view[os.write(self._fds[0], view):]
            self.paths = [f"/proc/self/fd/{fd}" for fd in self._fds]
            if not os.path.exists(self.paths[0]):
                raise OSError("no /proc/self/fd")
        except (AttributeError, OSError):  # no memfd here (not Linux, a sandbox that refuses it, no /proc)
            self.close()
            self._fds = []
            self._tmp = tempfile.TemporaryDirectory(prefix="gaitplan-c3d-")
            self.paths = [str(Path(self._tmp.name) / n) for n in ("in.c3d", "out.npz", "started")]
            Path(self.paths[0]).write_bytes(data)

    @property
    def fds(self) -> tuple[int, ...]:
        """The memory files' descriptors, which the child inherits (none for the temporary directory)."""
        return tuple(self._fds)

    def read(self, k: int) -> bytes:
        if self._fds:
            size = os.fstat(self._fds[k]).st_size
            return os.pread(self._fds[k], size, 0) if size else b""
        f = Path(self.paths[k])
        return f.read_bytes() if f.exists() else b""

    def close(self) -> None:
        for fd in self._fds:
            os.close(fd)
        if self._tmp is not None:
            self._tmp.cleanup()


def _read_in_child(data: bytes) -> C3DContent:
    files = _Files(data)
    try:
        # the child parses untrusted bytes: it gets no secret of the service (database, Redis, link key)
        env = {k: v for k, v in os.environ.items() if k in _ENV_KEPT} | {"OPENBLAS_NUM_THREADS": "1",
                                                                        "OMP_NUM_THREADS": "1"}
        try:
            r = subprocess.run([sys.executable, "-m", "solver.measured.c3d_file", *files.paths],
                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True, timeout=TIMEOUT_S, env=env, cwd=str(Path(__file__).resolve().parents[2]),
                               pass_fds=files.fds)
        except subprocess.TimeoutExpired:
            raise ValueError(f"file: not a readable C3D file (reading it took over {TIMEOUT_S:g} s)") from None
        except OSError as e:
            raise RuntimeError(f"the C3D reader's child process could not start: {e}") from None
        out = files.read(1)
        if r.returncode != 0 or not out:
            why = r.stderr.strip().splitlines()[-1][:300] if r.stderr.strip() else ""
            if not files.read(2):  # it died before ezc3d was imported: the install, not the file
                raise RuntimeError(f"the C3D reader's child process could not start (exit {r.returncode}): {why}")
            if r.returncode < 0 or "MemoryError" in why or "bad_alloc" in why:
                why = "its header or parameter sizes do not match its contents"
            raise ValueError(f"file: not a readable C3D file ({why[:200]})")
        with np.load(io.BytesIO(out), allow_pickle=False) as z:
            residuals = z["residuals"] if "residuals" in z.files else None
            return C3DContent(points=z["points"], residuals=residuals, rate=float(z["rate"]),
                              first_frame=int(z["first_frame"]), parameters=json.loads(str(z["parameters"])))
    finally:
        files.close()


def _declared_frames(src: str) -> int | None:
    """The frames the file's own header declares (words 4 and 5, 1-based first and last frame, in
    the byte order its parameter section names: 86 is big-endian); None where the last frame's
    16-bit word is full (a trial that long keeps its count elsewhere) or the header is short.
    ezc3d reads a file cut short (an interrupted copy or upload) without a word, as fewer frames,
    and rewrites its own header to match."""
    with open(src, "rb") as f:
        head = f.read(512)
        if len(head) < 10 or head[0] < 1:
            return None
        f.seek((head[0] - 1) * 512 + 3)
        processor = f.read(1)
    first, last = struct.unpack_from(">HH" if processor == b"\x56" else "<HH", head, 6)
    return None if last == 0xFFFF or last < first else last - first + 1


def _parse(src: str, out: str, started: str) -> int:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    import ezc3d

    with open(started, "wb") as mark:
        mark.write(b"1")

    try:
        c = ezc3d.c3d(src)
    except Exception as e:  # ezc3d raises RuntimeError or IOError with its own words
        print(str(e)[:200], file=sys.stderr)
        return 1
    params, header = c["parameters"], c["header"]
    read, declared = c["data"]["points"].shape[-1], _declared_frames(src)
    if c["data"]["points"].shape[1] and declared is not None and read < declared:
        print(f"it is cut short: it holds {read} of the {declared} frames its header declares", file=sys.stderr)
        return 1
    found: dict[str, Any] = {}
    more = sorted((n for n in params.get("POINT", {}) if _MORE_LABELS.match(n)), key=lambda n: int(n[6:]))
    for group, name in (*_PARAMETERS, *(("POINT", n) for n in more)):
        if group in params and name in params[group]:
            found[f"{group}:{name}"] = params[group][name]["value"]
    arrays: dict[str, Any] = {"points": np.asarray(c["data"]["points"], dtype=float),
                              "rate": float(header["points"]["frame_rate"]),
                              "first_frame": int(header["points"]["first_frame"]),
                              "parameters": json.dumps(found, default=lambda v: np.asarray(v).tolist())}
    residuals = c["data"].get("meta_points", {}).get("residuals")
    if residuals is not None:
        arrays["residuals"] = np.asarray(residuals, dtype=float)
    with open(out, "wb") as f:
        np.savez(f, **arrays)
    return 0


if __name__ == "__main__":
    raise SystemExit(_parse(sys.argv[1], sys.argv[2], sys.argv[3]))
