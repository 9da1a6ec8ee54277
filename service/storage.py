"""Database access: engine, sessions, migrations, API keys, the solution cache and job updates."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path
from typing import Any, cast

from sqlalchemy import CursorResult, Engine, Result, create_engine, event, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from solver.homotopy.between_patients import theta_distance
from solver.ocp.solution import GaitSolution

from .models import ApiKey, JobSolution, Solution, Tenant

MIGRATIONS = Path(__file__).resolve().parent.parent / "migrations"


def rowcount(result: Result[Any]) -> int:
    """The rows an UPDATE or DELETE matched. ``Session.execute`` is typed to return a ``Result``,
    which has no ``rowcount``; for these statements it is a ``CursorResult`` (SQLAlchemy's docs cast it)."""
    return cast(CursorResult[Any], result).rowcount


@lru_cache(maxsize=8)
def engine_for(url: str) -> Engine:
    """One engine per URL. Its pool never makes a request wait: a request can hold a connection
    while it waits for one of the API's threads (FastAPI runs dependency teardown and response
    validation there), so a bounded pool deadlocks under load until its timeout."""
    if url.startswith("sqlite"):
        eng = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30}, max_overflow=-1,
                            hide_parameters=True)
        path = eng.url.database
        if path and path != ":memory:":
            _owner_only(Path(path))

        @event.listens_for(eng, "connect")
        def _pragma(conn: Any, _: Any) -> None:
            cur = conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")  # WAL: no fsync per commit, never corrupt
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.execute("PRAGMA secure_delete=ON")  # an erased patient's rows are overwritten in the file
            cur.close()
            if path and path != ":memory:":
                _owner_only(Path(path))

        return eng
    # hide_parameters: an error's text (and so the log of a failed write) names no patient data
    return create_engine(url, pool_pre_ping=True, pool_size=20, max_overflow=-1, hide_parameters=True)


def _owner_only(db: Path) -> None:
    """The database file, its -wal and -shm: created, or kept, readable by their owner only. An
    existing file is never opened here: closing any descriptor of it releases every POSIX lock this
    process holds on it, and another process (a ``sqlite3 .backup``) then takes itself for the last
    user and deletes the WAL under our connections, with the writes they had committed."""
    db.parent.mkdir(parents=True, exist_ok=True)
    with contextlib.suppress(FileExistsError):
        os.close(os.open(db, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    for f in (db, db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")):
        with contextlib.suppress(FileNotFoundError):
            if f.stat().st_mode & 0o077:
                f.chmod(0o600)


def sessions(url: str) -> sessionmaker[Session]:
    return sessionmaker(engine_for(url), expire_on_commit=False)


@contextmanager
def session_scope(url: str) -> Iterator[Session]:
    s = sessions(url)()
    try:
        yield s
        s.commit()
    except BaseException:
        s.rollback()
        raise
    finally:
        s.close()


def migrate(url: str) -> None:
    """alembic upgrade head on ``url``."""
    from alembic import command
    from alembic.config import Config

    if url.startswith("sqlite"):
        engine_for(url)  # creates the file owner-only before Alembic's own engine opens it
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    command.upgrade(cfg, "head")


# -- API keys ---------------------------------------------------------------------------------


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def create_key(url: str, tenant: str, admin: bool = False) -> str:
    """A new API key for ``tenant`` (created if new); only its hash is stored."""
    tenant = tenant.strip()
    if not tenant or len(tenant) > 64 or not all(c.isalnum() or c in "-_." for c in tenant):
        raise ValueError("tenant: 1–64 letters, digits, '-', '_' or '.'")
    key = "gp_" + secrets.token_urlsafe(32)
    with session_scope(url) as s:
        if s.get(Tenant, tenant) is None:
            s.add(Tenant(id=tenant))
            s.flush()
        s.add(ApiKey(tenant_id=tenant, key_hash=hash_key(key), prefix=key[:10], admin=admin))
    return key


def key_row(s: Session, key: str) -> ApiKey | None:
    """The key's row unless it is unknown or revoked."""
    return s.scalar(select(ApiKey).where(ApiKey.key_hash == hash_key(key), ApiKey.revoked.is_(False)))


def tenant_for_key(s: Session, key: str) -> str | None:
    row = key_row(s, key)
    return row.tenant_id if row else None


# -- the solution cache -------------------------------------------------------------------------


def p_key(p: list[float]) -> str:
    return json.dumps([round(v, 12) for v in p])


def store_solution(s: Session, tenant: str, patient_id: str, sol: GaitSolution, replace: bool = False) -> int:
    """Store a converged solution of the patient under its family and p (once); its id. One gait
    per p: with ``replace`` (an analysis's answer), a stored gait at p that differs from ``sol``
    (another local gait, reached by another path) gives way to it, so that the answer's row holds
    the answer's gait."""
    key = p_key(sol.p)
    where = (Solution.tenant_id == tenant, Solution.patient_id == patient_id, Solution.family == sol.family,
             Solution.p_key == key)
    existing = s.scalar(select(Solution.id).where(*where))
    if existing is not None:
        if replace:
            row = s.get(Solution, existing)
            if row is not None and abs(row.objective - sol.objective) > 1e-12 * max(1.0, abs(sol.objective)):
                row.objective, row.data = sol.objective, sol.to_json()
                row.theta = list(sol.theta) or None
        return existing
    row = Solution(tenant_id=tenant, patient_id=patient_id, family=sol.family, p=list(sol.p), p_key=key,
                   objective=sol.objective, data=sol.to_json(), topology=sol.topology or None,
                   theta=list(sol.theta) or None)
    try:
        with s.begin_nested():
            s.add(row)
    except IntegrityError:  # stored by another process meanwhile: its id
        existing = s.scalar(select(Solution.id).where(*where))
        if existing is None:  # not that: e.g. the patient was erased meanwhile
            raise
        return existing
    return row.id


def cached_solutions(s: Session, tenant: str, family: str, near: list[float] | None = None,
                     limit: int = 200) -> list[GaitSolution]:
    """The tenant's stored solutions of ``family``, nearest to ``near`` first."""
    rows = s.execute(select(Solution.id, Solution.p).where(
        Solution.tenant_id == tenant, Solution.family == family)).all()
    if near is not None:
        rows = sorted(rows, key=lambda r: max(abs(a - b) for a, b in zip(r.p, near, strict=True)))
    ids = [r.id for r in rows[:limit]]
    if not ids:
        return []
    data = dict(s.execute(select(Solution.id, Solution.data).where(Solution.id.in_(ids))).all())
    return [GaitSolution.from_json(data[i]) for i in ids]


def other_patients_solutions(s: Session, tenant: str, topology: str, family: str, theta: list[float],
                             limit: int = 3) -> list[GaitSolution]:
    """The tenant's stored solutions of other patients of this topology, nearest in θ first
    (warm starts across patients, ``between_patients``)."""
    rows = s.execute(select(Solution.id, Solution.theta).where(
        Solution.tenant_id == tenant, Solution.topology == topology, Solution.family != family,
        Solution.theta.is_not(None))).all()
    rows = [r for r in rows if isinstance(r.theta, list) and len(r.theta) == len(theta)]
    rows = sorted(rows, key=lambda r: theta_distance(r.theta, theta))[:limit]
    if not rows:
        return []
    data = dict(s.execute(select(Solution.id, Solution.data).where(Solution.id.in_([r.id for r in rows]))).all())
    return [GaitSolution.from_json(data[r.id]) for r in rows]


def solution_at(s: Session, tenant: str, family: str, p: list[float]) -> GaitSolution | None:
    """The tenant's stored solution of ``family`` at exactly p, if any."""
    data = s.scalar(select(Solution.data).where(
        Solution.tenant_id == tenant, Solution.family == family, Solution.p_key == p_key(list(p))).limit(1))
    return GaitSolution.from_json(data) if data else None


def link(s: Session, job_id: str, solution_id: int, role: str) -> None:
    if s.get(JobSolution, (job_id, solution_id, role)) is None:
        s.add(JobSolution(job_id=job_id, solution_id=solution_id, role=role))


# -- jobs -------------------------------------------------------------------------------------


def request_hash(body: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()).hexdigest()
