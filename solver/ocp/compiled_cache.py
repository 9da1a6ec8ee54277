"""On-disk cache of compiled NLP solvers, so gcc runs once per model structure and machine.

A solver is keyed by everything that is baked into its graph (the model without its virtual
bounds, which are NLP parameters, and the transcription options) and by the CasADi version.
Writes are atomic, so concurrent workers never read half a file.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import casadi as ca

FORMAT_VERSION = "4"
"""Bump when the transcription changes in a way the key does not see."""


def cache_dir() -> Path:
    env = os.environ.get("GAITPLAN_CACHE_DIR")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "gaitplan"
    return base / "solvers"


def structure_key(parts: dict[str, Any]) -> str:
    blob = json.dumps({"v": FORMAT_VERSION, "casadi": ca.__version__, **parts}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


_SCRATCH: list[str] = []


@contextlib.contextmanager
def jit_scratch() -> Iterator[None]:
    """Run in a private scratch directory: CasADi's shell compiler writes its .c/.so files
    into the working directory, at build and at load time."""
    if not _SCRATCH:
        _SCRATCH.append(tempfile.mkdtemp(prefix="gaitplan-jit-"))
        atexit.register(shutil.rmtree, _SCRATCH[0], True)
    old = os.getcwd()
    os.chdir(_SCRATCH[0])
    try:
        yield
    finally:
        os.chdir(old)


def load_or_build(key: str, name: str, build: Callable[[], ca.Function]) -> tuple[ca.Function, bool]:
    """The cached Function ``name`` under ``key``, or ``build()`` it and store it; (f, was_cached)."""
    path = (cache_dir() / key / f"{name}.casadi").resolve()
    if path.exists():
        try:
            with jit_scratch():
                return ca.Function.load(str(path)), True
        except RuntimeError:
            path.unlink(missing_ok=True)
    with jit_scratch():
        f = build()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(fd)
    try:
        f.save(tmp)
        os.replace(tmp, path)
    except (OSError, RuntimeError) as e:  # not cached this time; the solver itself is fine
        warnings.warn(f"compiled solver {name} not cached: {e}", RuntimeWarning, stacklevel=2)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return f, False
