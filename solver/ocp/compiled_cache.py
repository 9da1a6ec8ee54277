"""On-disk cache of compiled NLP solvers, so gcc runs once per model structure and machine.

A solver is keyed by everything that is baked into its graph (the model without its virtual
bounds, which are NLP parameters, and the transcription options) and by the CasADi version.
Writes are atomic, so concurrent workers never read half a file.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import functools
import hashlib
import json
import os
import platform
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import casadi as ca

FORMAT_VERSION = "12"
"""Bump when the transcription changes in a way the key does not see."""


def cache_dir() -> Path:
    env = os.environ.get("GAITPLAN_CACHE_DIR")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "gaitplan"
    return base / "solvers"


def structure_key(parts: dict[str, Any]) -> str:
    version = ca.__version__  # type: ignore[attr-defined]  # set in casadi/__init__.py, missing from its stub
    blob = json.dumps({"v": FORMAT_VERSION, "casadi": version, **parts}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


_SCRATCH: dict[int, str] = {}
SCRATCH_PREFIX = "gaitplan-jit-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_scratch() -> None:
    """Scratch directories of processes that have exited without removing their own (killed)."""
    for d in Path(tempfile.gettempdir()).glob(f"{SCRATCH_PREFIX}*-*"):
        pid = d.name[len(SCRATCH_PREFIX):].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)


def _remove_own_scratch(pid: int, path: str) -> None:
    """At exit: the libraries this process has opened stay mapped after their files are unlinked.
    A forked child inherits the handler, not the directory."""
    if os.getpid() == pid:
        shutil.rmtree(path, ignore_errors=True)


def scratch_dir() -> str:
    """This process's private scratch directory, made on first use. Per process id: a forked
    child (a Celery worker's pool) gets its own, never its parent's."""
    pid = os.getpid()
    if pid not in _SCRATCH:
        _remove_stale_scratch()
        _SCRATCH[pid] = tempfile.mkdtemp(prefix=f"{SCRATCH_PREFIX}{pid}-")
        atexit.register(_remove_own_scratch, pid, _SCRATCH[pid])
    return _SCRATCH[pid]


@contextlib.contextmanager
def jit_scratch() -> Iterator[None]:
    """Run in this process's scratch directory: CasADi's shell compiler writes its .c/.so files
    there, at build and at load time (``multiple_shooting.JIT_DIRECTORY``)."""
    old = os.getcwd()
    os.chdir(scratch_dir())
    try:
        yield
    finally:
        os.chdir(old)


@functools.cache
def machine_tag() -> str:
    """The CPU the binaries were compiled for (gcc -march=native): a cache shared by machines of
    different CPUs never hands one an instruction it lacks."""
    lines = []
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            k = line.split(":", 1)[0].strip()
            if k in ("model name", "flags", "Features", "CPU part") and line not in lines:
                lines.append(line)
    blob = "\n".join([platform.machine(), platform.processor(), *lines])
    return hashlib.sha256(blob.encode()).hexdigest()[:8]


_LOADED: dict[Path, ca.Function] = {}
"""Functions this process has loaded or built, by path: a second patient of one topology (or a
second OCP of one patient) reuses them without reading the file again."""


def _load(path: Path) -> ca.Function | None:
    """The cached Function at ``path``, or None (a file CasADi cannot read is removed)."""
    if not path.exists():
        return None
    try:
        with jit_scratch():
            _LOADED[path] = ca.Function.load(str(path))
            return _LOADED[path]
    except RuntimeError:
        path.unlink(missing_ok=True)
        return None


@contextlib.contextmanager
def _building(path: Path) -> Iterator[None]:
    """Held while ``path`` is built: processes that miss the cache together (workers on a new
    machine) compile it once, the others wait and load it. The lock dies with its process."""
    with open(path.with_suffix(".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _path(key: str, name: str) -> Path:
    return (cache_dir() / f"{key}-{machine_tag()}" / f"{name}.casadi").resolve()


def is_cached(key: str, name: str) -> bool:
    """Whether ``load_or_build(key, name, …)`` would load rather than build."""
    path = _path(key, name)
    return path in _LOADED or path.exists()


def _save(f: ca.Function, path: Path) -> None:
    """Write ``f`` to ``path`` atomically, in the scratch directory: serializing reads the
    binaries back from there."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(fd)
    try:
        f.save(tmp)
        os.replace(tmp, path)
    except (OSError, RuntimeError) as e:  # not cached this time; the solver itself is fine
        warnings.warn(f"compiled solver {path.stem} not cached: {e}", RuntimeWarning, stacklevel=3)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def load_or_build(key: str, name: str, build: Callable[[], ca.Function]) -> tuple[ca.Function, bool]:
    """The cached Function ``name`` under ``key`` for this CPU, or ``build()`` it and store it;
    (f, was_cached)."""
    path = _path(key, name)
    if path in _LOADED:
        return _LOADED[path], True
    if (f := _load(path)) is not None:
        return f, True
    path.parent.mkdir(parents=True, exist_ok=True)
    with _building(path):
        # Another process may have built it while this one waited for the lock.
        if (f := _load(path)) is not None:
            return f, True
        with jit_scratch():
            f = build()
            _save(f, path)
    _LOADED[path] = f
    return f, False
