"""Databases for the service tests: a fresh SQLite file and the machine's Postgres (database test)."""

from __future__ import annotations

import contextlib
import copy
import os
from collections.abc import Iterator
from typing import Any

from sqlalchemy import create_engine, text

from service.models import Base
from solver.problems.gait7 import thesis_patient

POSTGRES_URL = os.environ.get("GAITPLAN_TEST_POSTGRES", "postgresql+psycopg://postgres@127.0.0.1:5432/test")


def reset_postgres(url: str = POSTGRES_URL) -> None:
    """Drop every table of ours (and Alembic's) so the migrations run on an empty database."""
    eng = create_engine(url)
    with eng.begin() as c:
        Base.metadata.drop_all(c)
        c.execute(text("DROP TABLE IF EXISTS alembic_version"))
    eng.dispose()


def free_port() -> int:
    """A TCP port on 127.0.0.1 nobody listens on right now."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextlib.contextmanager
def served(app: Any) -> Iterator[str]:
    """``app`` served by uvicorn on a free loopback port, in a thread; its base URL."""
    import threading
    import time

    import uvicorn

    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(10)


def fresh_database(kind: str, tmp_path_factory: Any) -> str:
    """A migrated, empty database: a new SQLite file, or the machine's Postgres reset."""
    from service.storage import migrate

    if kind == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'gaitplan.db'}"
    else:
        url = POSTGRES_URL
        reset_postgres(url)
    migrate(url)
    return url


def thesis_model() -> dict[str, Any]:
    return copy.deepcopy(thesis_patient().to_dict())


def intervention(p=(5.0, 5.0), box=((0.0, 10.0), (0.0, 10.0)), assessment="objective") -> dict[str, Any]:
    return {"p_nominal_deg": list(p), "box_deg": [list(b) for b in box], "assessment": assessment}
