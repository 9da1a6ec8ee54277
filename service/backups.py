"""Backups of the embedded SQLite database, and restoring one without bringing back whom the
clinics erased since it was taken.

A backup holds the patients of its day: restored as it is, it would resurrect every patient
erased after it. ``restore`` therefore replays the ledger of erasures (``erasure_ledger.py``) of
the database it replaces, of newer backups, or of exports (``gaitplan erasures --json``) onto the
restored copy before that copy goes live, and refuses where it has no ledger to replay unless told
that none is needed. On Postgres, restored with ``pg_restore``, the same replay is
``gaitplan erasures --replay``.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import os
import sqlite3
from dataclasses import dataclass
from pathlib import Path

from .erasure_ledger import (
    LedgerEntry,
    Replayed,
    copy_database,
    migrate_known,
    patients_in,
    read_ledger,
    remove_database,
    replay,
    stale_copies,
)
from .storage import engine_for


class DataDirBusy(RuntimeError):
    pass


def lock_path(data_dir: Path, url: str) -> Path:
    """Where the service's lock lies: beside its SQLite database (two data dirs may name one
    database file), else in the data dir."""
    if url.startswith("sqlite:///"):
        db = Path(url.removeprefix("sqlite:///"))
        return db.with_name(db.name + ".lock")
    return data_dir / "lock"


def lock(path: Path, what: str, exclusive: bool) -> int:
    """Shared by ``serve`` for its life and passed to every process it starts; exclusive for a
    ``restore``, which so never swaps the database under any process of a service (an API process
    or worker that outlives a killed ``serve`` included; a ``serve`` started after it shares the
    lock with them). The descriptor holding the lock, released when every process holding it has
    closed it or ended. DataDirBusy naming the file if it cannot be had."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o600)
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise DataDirBusy(f"{path} is held by " + ("a running `gaitplan serve` or one of its processes; stop "
                          "them" if exclusive else "a restore; wait for it") + f" before {what}") from None
    return fd


@dataclass
class Restored:
    backup: Path
    patients: int
    """In the restored database, after the replay."""
    replayed: Replayed
    replaced: Path | None
    """Where the database the restore replaced now lies (with its -wal), if there was one."""


def restore(db: Path, backup: Path, sources: list[str], ignore_current: bool, no_erasures_since: bool) -> Restored:
    """Put the SQLite backup ``backup`` in place of the database ``db``, with every erasure that
    ``db``'s ledger (unless ``ignore_current``) and ``sources`` record replayed onto it first.
    Without any ledger to replay (``db`` missing, or ignored, and no sources) it refuses unless
    ``no_erasures_since``. The caller holds the lock. ``db`` is moved aside, not deleted: it is
    the one copy of what was written since the backup. Nothing is left behind on a failure."""
    for leftover in stale_copies(db.parent):
        leftover.unlink(missing_ok=True)
    entries: list[LedgerEntry] = []
    read_current = db.exists() and not ignore_current
    if read_current:  # the WAL of a killed service into the file first: it may hold the latest erasures
        with contextlib.suppress(sqlite3.Error), contextlib.closing(sqlite3.connect(db)) as c:
            c.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        try:
            entries += read_ledger(str(db), db.parent)
        except ValueError as e:
            raise ValueError(f"{db}: its ledger of erasures cannot be read ({e}); pass the newest backup or "
                             "export with --erasures-from, and --ignore-current") from None
    for src in sources:
        entries += read_ledger(src, db.parent)
    if not read_current and not sources and not no_erasures_since:
        why = "--ignore-current was given" if db.exists() else f"{db} does not exist"
        raise ValueError(f"no ledger of erasures to replay ({why}): every patient erased after the backup would "
                         "come back. Pass --erasures-from the newest backup or an export of `gaitplan erasures "
                         "--json`, or --no-erasures-since to confirm that none was made after this backup")
    staged = db.with_name(f".{db.name}.restoring")
    remove_database(staged)
    url = f"sqlite:///{staged}"
    try:
        copy_database(backup, staged, live=False)
        try:
            migrate_known(url, backup)
            done = replay(url, entries)
            patients = patients_in(url)
        finally:
            engine_for(url).dispose()
        with contextlib.closing(sqlite3.connect(staged)) as c:
            c.execute("VACUUM")  # the erased rows' pages leave the file, not only its freelist
    except BaseException:
        remove_database(staged)
        raise
    replaced = None
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%S.%fZ")
    aside = db.with_name(f"{db.name}.replaced-{stamp}")
    for suffix in ("-wal", "-shm", ""):  # a WAL left beside no database would be applied to the new one
        old = db.with_name(db.name + suffix)
        if old.exists():
            target = aside.with_name(aside.name + suffix)
            if target.exists():
                raise ValueError(f"{target} exists: a database moved aside is never overwritten")
            replaced = aside
            old.rename(target)
    os.replace(staged, db)
    return Restored(backup=backup, patients=patients, replayed=done, replaced=replaced)
