"""Shared fixtures, and the markers for what a test needs beyond Python.

``postgres``, ``redis`` and ``browser`` tests are skipped, with the reason, where the machine lacks
that service; ``GAITPLAN_TEST_REQUIRE=postgres,redis,browser`` (set by ``.ci/run``) turns a missing
one into a failure instead. ``processes`` marks tests that start worker or service processes.
"""

from __future__ import annotations

import functools
import os
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from urllib.parse import urlsplit

import pytest

from solver.ocp.gait_ocp import GaitOCP
from solver.problems.gait7 import thesis_patient

from .service_helpers import POSTGRES_URL, free_port
from .stored_solutions import stored

NEEDS = ("postgres", "redis", "browser")


def _listening(host: str, port: int) -> bool:
    try:
        socket.create_connection((host, port), timeout=1.0).close()
        return True
    except OSError:
        return False


@functools.cache
def missing(need: str) -> str | None:
    """Why ``need`` is not available on this machine, or None."""
    if need == "postgres":
        u = urlsplit(POSTGRES_URL.replace("+psycopg", ""))
        ok = _listening(u.hostname or "127.0.0.1", u.port or 5432)
        return None if ok else f"no Postgres listening at {u.hostname}:{u.port} (GAITPLAN_TEST_POSTGRES)"
    if need == "redis":
        if not shutil.which("redis-server"):
            return "redis-server is not installed"
        return None if _listening("127.0.0.1", 6379) else "no Redis listening at 127.0.0.1:6379"
    if need == "browser":
        return None if shutil.which("chromium") else "Debian's chromium is not installed"
    raise ValueError(f"need: unknown {need!r}")


COMPILES = "test_calibration.py"
"""The first file: its first test starts the suite's one gcc compile (the gait OCP's solvers and
block derivatives, which the classical OCP reuses)."""
NEED_NO_SOLVER = ("test_fuzz_api.py", "test_switched_walker.py", "test_docs_offline.py",
                  "test_service_hardening.py", "test_block_derivatives.py", "test_api_process.py",
                  "test_service_clinic_data.py", "test_dependencies_down.py", "test_dynamics.py",
                  "test_service_api.py", "test_security.py", "test_switching_indicators.py",
                  "test_compiled_cache.py", "test_ocp_threads.py", "test_rocket_car.py", "test_sweep_parts.py",
                  "test_measured_gait.py", "test_report_parts.py", "test_simplest_walker.py",
                  "test_patient_model.py", "test_clinical.py", "test_radau.py", "test_cancel_watch.py",
                  "test_calibration_limits.py")
"""Files that never load the gait OCP's compiled solvers, slowest first: the other test process
runs them while the first compiles, instead of waiting for the compile."""
NEED_THE_SOLVER = ("test_service_worker.py", "test_gait_ocp.py", "test_sensitivity.py", "test_embedded_serve.py",
                   "test_restarts.py", "test_cli.py", "test_cli_clinic_data.py", "test_classical.py",
                   "test_reports.py", "test_worst_case.py", "test_reference_gaits.py")
"""The files that solve the gait OCP, slowest first (``pytest --durations``), so the long ones do
not meet at the end of the run. Under ``-n auto --dist loadfile --no-loadscope-reorder`` the test
processes take files in the order ``COMPILES``, ``NEED_NO_SOLVER``, ``NEED_THE_SOLVER``, then any
file not listed."""
FILE_ORDER = (COMPILES, *NEED_NO_SOLVER, *NEED_THE_SOLVER)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(FILE_ORDER)}
    items.sort(key=lambda it: rank.get(it.path.name, len(rank)))


def pytest_runtest_setup(item: pytest.Item) -> None:
    required = {s.strip() for s in os.environ.get("GAITPLAN_TEST_REQUIRE", "").split(",") if s.strip()}
    for need in NEEDS:
        if item.get_closest_marker(need) and (why := missing(need)):
            if need in required:
                pytest.fail(f"{need} is required here (GAITPLAN_TEST_REQUIRE): {why}", pytrace=False)
            pytest.skip(f"needs {need}: {why}")


@pytest.fixture(scope="session")
def patient():
    return thesis_patient()


@pytest.fixture(scope="session")
def ocp(patient):
    return GaitOCP(patient)


@pytest.fixture(scope="session")
def preop(ocp):
    """The thesis patient's g(p_pre), solved once per run by whichever test process asks first."""
    from solver.homotopy.patient_gait import solve_preop

    return stored(ocp, "preop", lambda: solve_preop(ocp))


@pytest.fixture
def own_redis() -> Iterator[tuple[int, list[subprocess.Popen], object]]:
    """A redis-server of the test's own on a free port, without persistence: (port, its processes,
    start()) so that a test can kill it and start it again."""
    server = shutil.which("redis-server")
    assert server, "redis-server is not installed"
    port = free_port()

    def start() -> subprocess.Popen:
        p = subprocess.Popen([server, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"],
                             stdout=subprocess.DEVNULL)
        t0 = time.time()
        while time.time() - t0 < 10:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                return p
            except OSError:
                time.sleep(0.05)
        raise AssertionError("redis-server did not start")

    procs = [start()]
    yield port, procs, start
    for p in procs:
        p.kill()
        p.wait()
