"""The ledger of erasures (``models.Erasure``): reading it from a database, a SQLite file or a JSON
export, and replaying it onto a database restored from an older backup, so that no patient a
clinic erased comes back.

A replayed entry erases the registration it names: the patient row whose ``created_at`` is the
entry's ``patient_created_at``, so that a pseudonym registered again later (a new child) is kept
whatever the clocks of the hosts involved. Entries from before migration 0011 name no
registration; they erase a patient registered at or before the erasure.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import os
import re
import sqlite3
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import AwareDatetime, BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, field_validator
from sqlalchemy import func, select
from sqlalchemy.exc import SQLAlchemyError

from .erasure import erase_rows, forget_pages
from .models import Erasure, Patient, now
from .params import PSEUDONYM
from .storage import engine_for, migrate, session_scope

SQLITE_MAGIC = b"SQLite format 3\x00"
TENANT = r"^[A-Za-z0-9._-]{1,64}$"
FUTURE_SLACK = dt.timedelta(minutes=5)
"""How far past this host's clock an exported erasure's time may lie (another host's clock runs ahead)."""


def utc(t: dt.datetime) -> dt.datetime:
    """SQLite gives back naive datetimes; ours are all UTC."""
    return t.replace(tzinfo=dt.UTC) if t.tzinfo is None else t.astimezone(dt.UTC)


class LedgerEntry(BaseModel):
    """One erasure: the clinic, the pseudonym, when (UTC), and when the erased registration was made."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    tenant: str = Field(pattern=TENANT)
    patient_id: str = Field(pattern=PSEUDONYM)
    erased_at: AwareDatetime
    patient_created_at: AwareDatetime | None = None

    @field_validator("erased_at", "patient_created_at")
    @classmethod
    def _in_utc(cls, t: dt.datetime | None) -> dt.datetime | None:
        return None if t is None else t.astimezone(dt.UTC)

    @property
    def key(self) -> tuple[str, str, dt.datetime]:
        return self.tenant, self.patient_id, self.erased_at


LEDGER = TypeAdapter(list[LedgerEntry])


def ledger_of(url: str) -> list[LedgerEntry]:
    """The erasures a migrated database records (migration 0010 copied in those its audit log
    recorded before the ledger existed)."""
    with session_scope(url) as s:
        rows = s.execute(select(Erasure.tenant_id, Erasure.patient_id, Erasure.erased_at, Erasure.patient_created_at)
                         .order_by(Erasure.erased_at)).all()
    return [LedgerEntry(tenant=t, patient_id=p, erased_at=utc(at),
                        patient_created_at=utc(made) if made is not None else None) for t, p, at, made in rows]


def read_ledger(source: str, workdir: Path) -> list[LedgerEntry]:
    """The erasures ``source`` records: a SQLite file (a backup or a replaced database, read from a
    private copy in ``workdir``; never written), its ``sqlite:///`` URL, another database's URL,
    or a JSON export of ``gaitplan erasures --json``. ValueError naming the source otherwise."""
    if source.startswith("sqlite:///"):
        source = source.removeprefix("sqlite:///")
    elif "://" in source:
        try:
            return ledger_of(source)
        except SQLAlchemyError as e:
            raise ValueError(f"{source}: no ledger of erasures can be read there "
                             f"({str(getattr(e, 'orig', e)).strip().splitlines()[0][:200]})") from None
    path = Path(source)
    try:
        with path.open("rb") as f:
            head = f.read(len(SQLITE_MAGIC))
    except OSError as e:
        raise ValueError(f"{source}: cannot be read ({e.strerror})") from None
    if head == SQLITE_MAGIC:
        with migrated_copy(path, workdir) as url:
            return ledger_of(url)
    try:
        entries = LEDGER.validate_json(path.read_bytes())
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(x) for x in first["loc"])
        raise ValueError(f"{source}: not a SQLite database, and not a ledger of erasures in JSON "
                         f"({where}: {first['msg']})") from None
    for i, entry in enumerate(entries):  # a database's own rows may carry a fast host's clock; an export is typed
        if entry.erased_at - FUTURE_SLACK > now():
            raise ValueError(f"{source}: {i}.erased_at: {entry.erased_at.isoformat()} lies in the future")
    return entries


READING = ".reading-"


@contextlib.contextmanager
def migrated_copy(path: Path, workdir: Path) -> Iterator[str]:
    """A private copy of a gaitplan SQLite file, migrated to this gaitplan's schema, as a URL; the
    file itself is only read. ValueError if it is not gaitplan's, or newer than this gaitplan."""
    tmp = workdir / f".{path.name}{READING}{os.getpid()}"
    url = f"sqlite:///{tmp}"
    try:
        # A WAL beside it (a database whose service was killed) holds commits the file does not: read it.
        copy_database(path, tmp, live=path.with_name(path.name + "-wal").exists())
        migrate_known(url, path)
        yield url
    finally:
        engine_for(url).dispose()
        remove_database(tmp)


def migrate_known(url: str, what: Path) -> None:
    """Migrate a copy of ``what``; ValueError if ``what`` is not gaitplan's or its schema is newer."""
    from alembic.util.exc import CommandError

    path = url.removeprefix("sqlite:///")
    with contextlib.closing(sqlite3.connect(path)) as c:
        tables = {r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if not {"patients", "alembic_version"} <= tables:
        raise ValueError(f"{what}: a SQLite database, but not gaitplan's (it has no patients or alembic_version table)")
    try:
        migrate(url)
    except CommandError as e:
        raise ValueError(f"{what}: its schema is not one this gaitplan knows ({e}); a newer gaitplan "
                         "wrote it") from None


def copy_database(src: Path, dest: Path, live: bool) -> None:
    """A consistent copy of the SQLite database ``src`` at ``dest``, a new file readable by its
    owner only, in one file (no WAL). ``live``: a running service may be writing ``src``; else
    ``src`` is a static file (a backup, perhaps on read-only media) and is opened immutable.
    ValueError naming ``src`` or ``dest`` if either cannot be used."""
    try:
        with src.open("rb") as f:
            if f.read(len(SQLITE_MAGIC)) != SQLITE_MAGIC:
                raise ValueError(f"{src}: not a SQLite database")
    except OSError as e:
        raise ValueError(f"{src}: cannot be read ({e.strerror})") from None
    try:
        os.close(os.open(dest, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    except OSError as e:
        raise ValueError(f"{dest}: cannot be created ({e.strerror})") from None
    try:
        source = sqlite3.connect(src.resolve().as_uri() + ("?mode=ro" if live else "?mode=ro&immutable=1"), uri=True)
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
    except sqlite3.DatabaseError as e:
        remove_database(dest)
        raise ValueError(f"{src}: cannot be copied ({e})") from None
    except BaseException:
        remove_database(dest)
        raise


def remove_database(path: Path) -> None:
    for f in (path, path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm"),
              path.with_name(path.name + "-journal")):
        f.unlink(missing_ok=True)


@dataclass
class Replayed:
    """What a replay did: the patients it erased, those it kept because they were registered
    again after their erasure, and the ledger entries it added."""

    erased: list[LedgerEntry] = field(default_factory=list)
    kept_newer: list[LedgerEntry] = field(default_factory=list)
    recorded: int = 0


def _is_the_erased(created: dt.datetime, e: LedgerEntry) -> bool:
    """The registration made at ``created`` is the one ``e`` erased."""
    if e.patient_created_at is not None:
        return utc(created) == e.patient_created_at
    return utc(created) <= e.erased_at


def replay(url: str, entries: Iterable[LedgerEntry]) -> Replayed:
    """Erase, in the database at ``url``, every registration an entry names (whatever its jobs'
    states), and add the entries to its ledger, so that a restore from an older backup still
    replays them."""
    out = Replayed()
    with session_scope(url) as s:
        known = {(t, p, utc(at)) for t, p, at in s.execute(
            select(Erasure.tenant_id, Erasure.patient_id, Erasure.erased_at))}
        for e in sorted({e.key: e for e in entries}.values(), key=lambda e: e.erased_at):
            patient = s.get(Patient, (e.tenant, e.patient_id))
            if patient is not None and _is_the_erased(patient.created_at, e):
                erase_rows(s, e.tenant, e.patient_id)
                s.expunge(patient)  # the bulk delete leaves it in the session: the next entry must not find it
                out.erased.append(e)
            elif patient is not None:
                out.kept_newer.append(e)
            if e.key not in known:
                s.add(Erasure(tenant_id=e.tenant, patient_id=e.patient_id, erased_at=e.erased_at,
                              patient_created_at=e.patient_created_at))
                known.add(e.key)
                out.recorded += 1
        s.commit()
        forget_pages(s, "replay of erasures")
    return out


def patients_in(url: str) -> int:
    with session_scope(url) as s:
        return s.scalar(select(func.count()).select_from(Patient)) or 0


def export(entries: list[LedgerEntry]) -> str:
    return json.dumps([e.model_dump(mode="json") for e in entries], indent=1)


def stale_copies(workdir: Path) -> list[Path]:
    """Private copies a killed replay or restore left in ``workdir`` (they may hold erased patients)."""
    return [p for p in workdir.iterdir() if p.name.startswith(".") and (
        re.search(rf"{READING}\d+(-wal|-shm|-journal)?$", p.name) or ".restoring" in p.name)]
