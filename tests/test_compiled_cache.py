"""The compiled-solver cache: processes that miss it together build once; a damaged file is rebuilt;
whether a solver is cached can be asked before loading it; processes that load one write its
binaries only into their own scratch directories."""

from __future__ import annotations

import multiprocessing
import time
from pathlib import Path

import casadi as ca

from solver.ocp import compiled_cache
from solver.transcription.multiple_shooting import compiled


def _square() -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function("square", [x], [x * x])


def _build_in(cache: str, log: str) -> float:
    import os

    os.environ["GAITPLAN_CACHE_DIR"] = cache

    def build() -> ca.Function:
        with open(log, "a") as f:
            f.write("built\n")
        time.sleep(3.0)
        return _square()

    f, _ = compiled_cache.load_or_build("k", "square", build)
    return float(f(3.0))


def test_processes_that_miss_together_build_once(tmp_path):
    log = tmp_path / "builds.log"
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(3) as pool:
        values = pool.starmap(_build_in, [(str(tmp_path / "cache"), str(log))] * 3)
    assert values == [9.0, 9.0, 9.0]
    assert log.read_text().splitlines() == ["built"]


def test_a_damaged_file_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("GAITPLAN_CACHE_DIR", str(tmp_path))
    compiled_cache._LOADED.clear()
    f, cached = compiled_cache.load_or_build("k2", "square", _square)
    assert not cached and float(f(2.0)) == 4.0
    [path] = Path(tmp_path).glob("solvers/k2-*/square.casadi")
    path.write_bytes(b"not a casadi file")
    compiled_cache._LOADED.clear()
    f, cached = compiled_cache.load_or_build("k2", "square", _square)
    assert not cached and float(f(5.0)) == 25.0


def test_is_cached_says_whether_a_load_would_build(tmp_path, monkeypatch):
    """What the CLI asks before it announces a compile: false before the build, true after, in
    this process and in a new one (the file), and false again in another cache."""
    monkeypatch.setenv("GAITPLAN_CACHE_DIR", str(tmp_path / "a"))
    compiled_cache._LOADED.clear()
    assert not compiled_cache.is_cached("k3", "square")
    compiled_cache.load_or_build("k3", "square", _square)
    assert compiled_cache.is_cached("k3", "square")
    compiled_cache._LOADED.clear()
    assert compiled_cache.is_cached("k3", "square") and not compiled_cache.is_cached("k3", "cube")
    monkeypatch.setenv("GAITPLAN_CACHE_DIR", str(tmp_path / "b"))
    assert not compiled_cache.is_cached("k3", "square")


def _sin_x() -> ca.Function:
    x = ca.SX.sym("x")
    return compiled(ca.Function("sin_x", [x], [ca.sin(x) * x]))


def _load_in(cache: str) -> tuple[str, list[str], float]:
    """Load the cached ``sin_x`` in a new process: (its scratch directory, the binaries in it, f(2))."""
    import os

    os.environ["GAITPLAN_CACHE_DIR"] = cache
    f, cached = compiled_cache.load_or_build("k4", "sin_x", _sin_x)
    assert cached
    scratch = compiled_cache.scratch_dir()
    return scratch, sorted(n for n in os.listdir(scratch) if n.endswith(".so")), float(f(2.0))


def test_processes_that_load_a_compiled_function_write_only_their_own_files(tmp_path, monkeypatch):
    """A loaded Function writes its embedded binary back to disk before opening it. Processes
    that load one cached file write it into their own scratch directories, never where it was
    compiled nor into each other's: one rewriting a library another has mapped is a bus error."""
    monkeypatch.setenv("GAITPLAN_CACHE_DIR", str(tmp_path))
    compiled_cache._LOADED.clear()
    f, cached = compiled_cache.load_or_build("k4", "sin_x", _sin_x)
    assert not cached
    builder = Path(compiled_cache.scratch_dir())
    before = {p.name: p.stat().st_mtime_ns for p in builder.iterdir()}
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        loads = pool.map(_load_in, [str(tmp_path)] * 2)
    assert {p.name: p.stat().st_mtime_ns for p in builder.iterdir()} == before
    (scratch_a, so_a, va), (scratch_b, so_b, vb) = loads
    assert len({scratch_a, scratch_b, str(builder)}) == 3
    assert so_a and so_a == so_b and va == vb == float(f(2.0))


def test_a_forked_child_has_its_own_scratch_directory():
    """A Celery worker's pool forks: its children load solvers into directories of their own."""
    parent = compiled_cache.scratch_dir()
    with multiprocessing.get_context("fork").Pool(1) as pool:
        child = pool.apply(compiled_cache.scratch_dir)
    assert child != parent and Path(parent).is_dir()
