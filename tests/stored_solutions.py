"""Solutions solved once per test run and shared by every test process: the first process to
need one solves it and stores it beside the compiled solvers, the others wait and read it.

A stored solution is keyed by its OCP's solution family, its p and a hash of the solver's source,
so a change to the solver is never tested against an answer of the code before it.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from solver.ocp.compiled_cache import cache_dir
from solver.ocp.gait_ocp import GaitOCP
from solver.ocp.solution import GaitSolution

SOLVER = Path(__file__).resolve().parent.parent / "solver"


@functools.cache
def solver_source_hash() -> str:
    h = hashlib.sha256()
    for f in sorted(SOLVER.rglob("*.py")):
        h.update(f.relative_to(SOLVER).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def stored(ocp: GaitOCP, name: str, solve: Callable[[], GaitSolution]) -> GaitSolution:
    """The converged solution ``name`` of ``ocp``: read if this run stored it, else ``solve()``d
    (under a file lock, so that processes asking together solve it once) and stored."""
    path = cache_dir().parent / "test-solutions" / f"{ocp.solution_family}-{solver_source_hash()}-{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_suffix(".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            return GaitSolution.from_json(path.read_text())
        sol = solve()
        assert sol.success, sol.reason
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(sol.to_json())
        os.replace(tmp, path)
        return sol
