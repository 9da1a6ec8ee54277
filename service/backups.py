"""Backups of the embedded SQLite database, and restoring one without bringing back whom the
clinics erased since it was taken.

A backup holds the patients of its day: restored as it is, it would resurrect every patient
erased after it. ``restore`` therefore replays the ledger of erasures (``models.Erasure``) of the
database it replaces, of newer backups, or of exports (``gaitplan erasures --json``) onto the
restored copy before that copy goes live. On Postgres, restored with ``pg_restore``, the same
replay is ``gaitplan erasures --replay``.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import os
import sqlite3
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import AwareDatetime, BaseModel, ConfigDict, TypeAdapter, ValidationError
from sqlalchemy import func, select

from .erasure import erase_rows, forget_pages
from .models import Erasure, Patient
from .storage import engine_for, migrate, session_scope

SQLITE_MAGIC = b"SQLite format 3\x00"


class LedgerEntry(BaseModel):
    """One erasure: the clinic, the pseudonym, when (UTC)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    tenant: str
    patient_id: str
    erased_at: AwareDatetime


LEDGER = TypeAdapter(list[LedgerEntry])


def _utc(t: dt.datetime) -> dt.datetime:
    """SQLite gives back naive datetimes; ours are all UTC."""
    return t.replace(tzinfo=dt.UTC) if t.tzinfo is None else t.astimezone(dt.UTC)


def ledger_of(url: str) -> list[LedgerEntry]:
    """The erasures a database records (its migration 0010 copied in those its audit log recorded
    before the ledger existed)."""
    with session_scope(url) as s:
        rows = s.execute(select(Erasure.tenant_id, Erasure.patient_id, Erasure.erased_at)
                         .order_by(Erasure.erased_at)).all()
    return [LedgerEntry(tenant=t, patient_id=p, erased_at=_utc(at)) for t, p, at in rows]


def read_ledger(source: str, workdir: Path) -> list[LedgerEntry]:
    """The erasures ``source`` records: a database URL, a SQLite file (a backup, or a replaced
    database; read from a private copy in ``workdir``) or a JSON export of ``gaitplan erasures
    --json``. ValueError naming the source if it is none of these."""
    if "://" in source:
        return ledger_of(source)
    path = Path(source)
    try:
        head = path.open("rb").read(len(SQLITE_MAGIC))
    except OSError as e:
        raise ValueError(f"{source}: cannot be read ({e.strerror})") from None
    if head == SQLITE_MAGIC:
        with _sqlite_copy(path, workdir) as url:
            return ledger_of(url)
    try:
        return LEDGER.validate_json(path.read_bytes())
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(x) for x in first["loc"])
        raise ValueError(f"{source}: not a SQLite database, and not a ledger of erasures in JSON "
                         f"({where}: {first['msg']})") from None


@contextlib.contextmanager
def _sqlite_copy(path: Path, workdir: Path) -> Iterator[str]:
    """A migrated private copy of a SQLite file, as a URL: a backup is only ever read, and one
    taken before a migration is read through the current schema."""
    tmp = workdir / f".{path.name}.reading-{os.getpid()}"
    url = f"sqlite:///{tmp}"
    try:
        copy_database(path, tmp)
        migrate(url)
        yield url
    finally:
        engine_for(url).dispose()
        for f in (tmp, tmp.with_name(tmp.name + "-wal"), tmp.with_name(tmp.name + "-shm")):
            f.unlink(missing_ok=True)


def copy_database(src: Path, dest: Path) -> None:
    """A consistent copy of the SQLite database ``src`` (which a running service may be writing)
    at ``dest``, a new file readable by its owner only, in one file (no WAL). ValueError if
    ``src`` is no SQLite database or fails its integrity check."""
    try:
        with src.open("rb") as f:
            if f.read(len(SQLITE_MAGIC)) != SQLITE_MAGIC:
                raise ValueError(f"{src}: not a SQLite database")
    except OSError as e:
        raise ValueError(f"{src}: cannot be read ({e.strerror})") from None
    os.close(os.open(dest, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    try:
        source = sqlite3.connect(f"file:{src}?mode=ro", uri=True)
        target = sqlite3.connect(dest)
        try:
            source.backup(target)
            target.execute("PRAGMA journal_mode=DELETE")
            ok = target.execute("PRAGMA integrity_check").fetchone()[0]
        finally:
            target.close()
            source.close()
        if ok != "ok":
            raise ValueError(f"{src}: fails SQLite's integrity check ({ok})")
    except BaseException:
        dest.unlink(missing_ok=True)
        raise


@dataclass
class Replayed:
    """What a replay did: the patients it erased, those it kept because they were registered
    again after their erasure, and the ledger entries it added."""

    erased: list[LedgerEntry] = field(default_factory=list)
    kept_newer: list[LedgerEntry] = field(default_factory=list)
    recorded: int = 0


def replay(url: str, entries: Iterable[LedgerEntry]) -> Replayed:
    """Erase, in the database at ``url``, every patient an entry names that was registered before
    its erasure (whatever its jobs' states), and add the entries to its ledger, so that a restore
    from an older backup still replays them. A patient registered again after the erasure is a new
    patient of that pseudonym, and is kept."""
    out = Replayed()
    with session_scope(url) as s:
        known = {(t, p, _utc(at)) for t, p, at in s.execute(
            select(Erasure.tenant_id, Erasure.patient_id, Erasure.erased_at))}
        for e in sorted(set(entries), key=lambda e: e.erased_at):
            patient = s.get(Patient, (e.tenant, e.patient_id))
            if patient is not None and _utc(patient.created_at) <= e.erased_at:
                erase_rows(s, e.tenant, e.patient_id)
                out.erased.append(e)
            elif patient is not None:
                out.kept_newer.append(e)
            if (e.tenant, e.patient_id, _utc(e.erased_at)) not in known:
                s.add(Erasure(tenant_id=e.tenant, patient_id=e.patient_id, erased_at=e.erased_at))
                known.add((e.tenant, e.patient_id, _utc(e.erased_at)))
                out.recorded += 1
        s.commit()
        forget_pages(s, "replay of erasures")
    return out


def patients_in(url: str) -> int:
    with session_scope(url) as s:
        return s.scalar(select(func.count()).select_from(Patient)) or 0


@dataclass
class Restored:
    backup: Path
    patients: int
    """In the restored database, after the replay."""
    replayed: Replayed
    replaced: Path | None
    """Where the database the restore replaced now lies (with its -wal), if there was one."""


def restore(db: Path, backup: Path, sources: list[str], ignore_current: bool) -> Restored:
    """Put the SQLite backup ``backup`` in place of the database ``db``, with every erasure that
    ``db``'s ledger (unless ``ignore_current``) and ``sources`` record replayed onto it first.
    The service must be stopped (the caller holds the data dir's lock). ``db`` is moved aside, not
    deleted: it is the one copy that holds what was written since the backup."""
    entries: list[LedgerEntry] = []
    if db.exists() and not ignore_current:
        try:
            entries += read_ledger(str(db), db.parent)
        except (ValueError, sqlite3.DatabaseError, OSError) as e:
            raise ValueError(f"{db}: its ledger of erasures cannot be read ({e}); pass the newest backup or "
                             "export with --erasures-from, and --ignore-current") from None
    for src in sources:
        entries += read_ledger(src, db.parent)
    staged = db.with_name(f".{db.name}.restoring")
    for f in (staged, staged.with_name(staged.name + "-wal"), staged.with_name(staged.name + "-shm")):
        f.unlink(missing_ok=True)
    copy_database(backup, staged)
    url = f"sqlite:///{staged}"
    try:
        migrate(url)
        done = replay(url, entries)
        patients = patients_in(url)
    finally:
        engine_for(url).dispose()
    with contextlib.closing(sqlite3.connect(staged)) as c:
        c.execute("VACUUM")  # the erased rows' pages leave the file, not only its freelist
    replaced = None
    if db.exists():
        stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
        replaced = db.with_name(f"{db.name}.replaced-{stamp}")
        for suffix in ("-wal", "-shm", ""):  # the WAL keeps its database's name, or its writes are lost
            old = db.with_name(db.name + suffix)
            if old.exists():
                old.rename(replaced.with_name(replaced.name + suffix))
    os.replace(staged, db)
    return Restored(backup=backup, patients=patients, replayed=done, replaced=replaced)


class DataDirBusy(RuntimeError):
    pass


def lock_data_dir(data_dir: Path, what: str) -> int:
    """Taken by ``serve`` for its life and by ``restore``: a restore never swaps the database under
    a running service, and two services never share a data dir. The descriptor holding the lock
    (released when it is closed, or the process ends; children never inherit it). DataDirBusy
    naming the data dir if another process holds it."""
    import fcntl

    fd = os.open(data_dir / "lock", os.O_CREAT | os.O_RDWR, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise DataDirBusy(f"{data_dir} is in use by a running `gaitplan serve`; stop it before {what}") from None
    return fd


def export(entries: list[LedgerEntry]) -> str:
    return json.dumps([e.model_dump(mode="json") for e in entries], indent=1)
