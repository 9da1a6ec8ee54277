"""What gaitplan reads of a C3D file, parsed by ezc3d in a child process bounded in memory and time.

ezc3d trusts a file's header and parameter sizes: a few flipped bytes make it allocate gigabytes
or crash with a segmentation fault, which in the service would take the API process (and every
request on it) down. The child (``python -m solver.measured.c3d_file IN OUT STARTED``) reads the
file and writes the points and parameters gaitplan uses to an ``.npz``; a child that crashes, runs
out of its address space (``MEMORY_BYTES``) or of time (``TIMEOUT_S``) after importing ezc3d (it
touches STARTED) is a file that is not a readable C3D, one that dies before is a broken install.
It inherits no secret of the service's environment; at most ``MAX_CHILDREN`` run at once. The
files it touches live in a temporary directory removed when it returns.
"""

from __future__ import annotations

import json
import os
import resource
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
               ("EVENT", "TIMES"), ("EVENT", "SUBJECTS"))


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
    the file has."""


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


def _read_in_child(data: bytes) -> C3DContent:
    with tempfile.TemporaryDirectory(prefix="gaitplan-c3d-") as tmp:
        src, out = Path(tmp) / "in.c3d", Path(tmp) / "out.npz"
        src.write_bytes(data)
        # the child parses untrusted bytes: it gets no secret of the service (database, Redis, link key)
        env = {k: v for k, v in os.environ.items() if k in _ENV_KEPT} | {"OPENBLAS_NUM_THREADS": "1",
                                                                        "OMP_NUM_THREADS": "1"}
        started = Path(tmp) / "started"
        try:
            r = subprocess.run([sys.executable, "-m", "solver.measured.c3d_file", str(src), str(out), str(started)],
                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True, timeout=TIMEOUT_S, env=env, cwd=str(Path(__file__).resolve().parents[2]))
        except subprocess.TimeoutExpired:
            raise ValueError(f"file: not a readable C3D file (reading it took over {TIMEOUT_S:g} s)") from None
        except OSError as e:
            raise RuntimeError(f"the C3D reader's child process could not start: {e}") from None
        if r.returncode != 0 or not out.exists():
            why = r.stderr.strip().splitlines()[-1][:300] if r.stderr.strip() else ""
            if not started.exists():  # it died before ezc3d was imported: the install, not the file
                raise RuntimeError(f"the C3D reader's child process could not start (exit {r.returncode}): {why}")
            if r.returncode < 0 or "MemoryError" in why or "bad_alloc" in why:
                why = "its header or parameter sizes do not match its contents"
            raise ValueError(f"file: not a readable C3D file ({why[:200]})")
        with np.load(out, allow_pickle=False) as z:
            residuals = z["residuals"] if "residuals" in z.files else None
            return C3DContent(points=z["points"], residuals=residuals, rate=float(z["rate"]),
                              first_frame=int(z["first_frame"]), parameters=json.loads(str(z["parameters"])))


def _parse(src: str, out: str, started: str) -> int:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    import ezc3d

    Path(started).touch()

    try:
        c = ezc3d.c3d(src)
    except Exception as e:  # ezc3d raises RuntimeError or IOError with its own words
        print(str(e)[:200], file=sys.stderr)
        return 1
    params, header = c["parameters"], c["header"]
    found: dict[str, Any] = {}
    for group, name in _PARAMETERS:
        if group in params and name in params[group]:
            found[f"{group}:{name}"] = params[group][name]["value"]
    arrays: dict[str, Any] = {"points": np.asarray(c["data"]["points"], dtype=float),
                              "rate": float(header["points"]["frame_rate"]),
                              "first_frame": int(header["points"]["first_frame"]),
                              "parameters": json.dumps(found, default=lambda v: np.asarray(v).tolist())}
    residuals = c["data"].get("meta_points", {}).get("residuals")
    if residuals is not None:
        arrays["residuals"] = np.asarray(residuals, dtype=float)
    np.savez(out, **arrays)
    return 0


if __name__ == "__main__":
    raise SystemExit(_parse(sys.argv[1], sys.argv[2], sys.argv[3]))
