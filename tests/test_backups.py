"""Backups and restores that never bring an erased patient back (service/backups.py), through the
CLI as a hospital's IT runs it: ``gaitplan backup``, ``gaitplan restore``, ``gaitplan erasures``."""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import json
import os
import shutil
import sqlite3
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from alembic import command
from alembic.config import Config
from fastapi.testclient import TestClient
from sqlalchemy import func, insert, select, text
from sqlalchemy.exc import IntegrityError

from service.app import create_app
from service.backups import DataDirBusy, lock, lock_path
from service.cli import main
from service.erasure_ledger import utc
from service.models import ApiKey, AuditEvent, Erasure, Patient, Solution, Tenant
from service.settings import Settings
from service.storage import MIGRATIONS, create_key, engine_for, session_scope

from .service_helpers import fresh_database, reset_postgres, thesis_model

MARK = 27.1828182
"""An upper-body mass no other patient has: its digits in a database file are that patient's data."""


@pytest.fixture
def data_dir(tmp_path, monkeypatch):
    monkeypatch.delenv("DATABASE_URL", raising=False)
    d = tmp_path / "data"
    assert main(["migrate", "--data-dir", str(d)]) == 0
    return d


def _url(d: Path) -> str:
    return f"sqlite:///{d / 'gaitplan.db'}"


class Clinic:
    """The API of one database, as a clinic's key uses it."""

    def __init__(self, url: str, tenant: str = "clinic-a") -> None:
        self.app = create_app(Settings(DATABASE_URL=url), enqueue=lambda _: None)
        self.auth = {"Authorization": f"Bearer {create_key(url, tenant)}"}

    def __enter__(self) -> Clinic:
        self.client = TestClient(self.app).__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.client.__exit__(*exc)

    def register(self, pid: str, mass: float = 50.0) -> None:
        model = thesis_model()
        model["segments"]["upper_body"]["mass_kg"] = mass
        assert self.client.post("/patients", json={"id": pid, "model": model}, headers=self.auth).status_code == 201

    def erase(self, pid: str) -> None:
        assert self.client.delete(f"/patients/{pid}", headers=self.auth).status_code == 204

    def patients(self) -> set[str]:
        return {p["id"] for p in self.client.get("/patients", headers=self.auth).json()}


def _patients(url: str) -> set[tuple[str, str]]:
    """Read afresh: a pooled connection of this process would still see the file a restore replaced."""
    engine_for(url).dispose()
    with session_scope(url) as s:
        return {(t, p) for t, p in s.execute(select(Patient.tenant_id, Patient.id))}


def test_a_restore_replays_every_erasure_made_after_the_backup(data_dir, tmp_path, capsys):
    url = _url(data_dir)
    with Clinic(url) as a:
        for pid, mass in (("erased-after", MARK), ("kept", 50.0), ("again", 51.0)):
            a.register(pid, mass)
        backup = tmp_path / "monday.db"
        assert main(["backup", str(backup), "--data-dir", str(data_dir)]) == 0  # while the service runs
        assert stat.S_IMODE(backup.stat().st_mode) == 0o600
        assert str(MARK).encode() in backup.read_bytes()
        a.erase("erased-after")
        a.erase("again")
        a.register("again", 52.0)  # the pseudonym given to a new child after the erasure
        a.register("new-since")
        tuesday = tmp_path / "tuesday.db"
        assert main(["backup", str(tuesday), "--data-dir", str(data_dir)]) == 0
    engine_for(url).dispose()
    capsys.readouterr()

    assert main(["restore", str(backup), "--data-dir", str(data_dir)]) == 0
    out = capsys.readouterr().out
    assert "2 patients erased again" in out and "clinic-a/erased-after" in out
    assert _patients(url) == {("clinic-a", "kept")}  # what the backup held, less what was erased since
    db = data_dir / "gaitplan.db"
    for f in (db, db.with_name(db.name + "-wal")):
        if f.exists():
            assert str(MARK).encode() not in f.read_bytes(), f
    assert stat.S_IMODE(db.stat().st_mode) == 0o600
    replaced = [p for p in data_dir.iterdir() if p.name.startswith("gaitplan.db.replaced-")]
    assert replaced and "delete it once the restore is checked" in out
    with session_scope(url) as s:  # the ledger travels with the restored database
        assert s.scalar(select(func.count()).select_from(Erasure)) == 2
    with Clinic(url) as a:
        assert a.patients() == {"kept"}

    # A newer backup holds the pseudonym's new child: its older erasure does not touch it.
    engine_for(url).dispose()
    assert main(["restore", str(tuesday), "--data-dir", str(data_dir)]) == 0
    out = capsys.readouterr().out
    assert "0 patients erased again" in out and "kept clinic-a/again: registered again" in out
    assert _patients(url) == {("clinic-a", "kept"), ("clinic-a", "again"), ("clinic-a", "new-since")}


def test_a_lost_database_is_restored_with_the_erasures_of_a_newer_backup_or_an_export(data_dir, tmp_path, capsys):
    url = _url(data_dir)
    with Clinic(url) as a:
        a.register("p-1", MARK)
        a.register("p-2")
        old = tmp_path / "old.db"
        assert main(["backup", str(old), "--data-dir", str(data_dir)]) == 0
        a.erase("p-1")
        newer = tmp_path / "newer.db"
        assert main(["backup", str(newer), "--data-dir", str(data_dir)]) == 0
        a.erase("p-2")
    capsys.readouterr()
    assert main(["erasures", "--json", "--data-dir", str(data_dir)]) == 0
    export = tmp_path / "erasures.json"
    export.write_text(capsys.readouterr().out)
    assert [e["patient_id"] for e in json.loads(export.read_text())] == ["p-1", "p-2"]
    engine_for(url).dispose()
    (data_dir / "gaitplan.db").write_bytes(b"\0" * 4096)  # the disk failed: no ledger to read

    assert main(["restore", str(old), "--data-dir", str(data_dir)]) == 2
    err = capsys.readouterr().err
    assert "its ledger of erasures cannot be read" in err and "--ignore-current" in err
    assert main(["restore", str(old), "--data-dir", str(data_dir), "--ignore-current",
                 "--erasures-from", str(newer)]) == 0
    assert _patients(url) == {("clinic-a", "p-2")}  # the newer backup knew of p-1's erasure only
    engine_for(url).dispose()
    assert main(["restore", str(old), "--data-dir", str(data_dir), "--ignore-current",
                 "--erasures-from", str(export)]) == 0
    assert _patients(url) == set()


def _backed_up(data_dir: Path, tmp_path: Path, pid: str, erase: bool = False) -> Path:
    """``pid`` registered and backed up (then erased, if ``erase``); the backup."""
    url = _url(data_dir)
    with Clinic(url) as a:
        a.register(pid)
        backup = tmp_path / "b.db"
        assert main(["backup", str(backup), "--data-dir", str(data_dir)]) == 0
        if erase:
            a.erase(pid)
    engine_for(url).dispose()
    return backup


def test_without_a_ledger_to_replay_a_restore_refuses_unless_told_none_is_needed(data_dir, tmp_path, capsys):
    backup = _backed_up(data_dir, tmp_path, "n-1", erase=True)
    capsys.readouterr()
    assert main(["restore", str(backup), "--data-dir", str(data_dir), "--ignore-current"]) == 2
    assert "no ledger of erasures to replay (--ignore-current was given)" in capsys.readouterr().err
    fresh = tmp_path / "new-machine"
    fresh.mkdir()
    assert main(["restore", str(backup), "--data-dir", str(fresh)]) == 2
    assert "does not exist): every patient erased after the backup would come back" in capsys.readouterr().err
    assert not list(fresh.iterdir()) or all(p.name.endswith(".lock") for p in fresh.iterdir())
    assert main(["restore", str(backup), "--data-dir", str(fresh), "--no-erasures-since"]) == 0
    assert _patients(_url(fresh)) == {("clinic-a", "n-1")}  # as told: the backup as it is


def test_a_wal_left_beside_no_database_is_moved_aside_not_applied(data_dir, tmp_path, capsys):
    backup = _backed_up(data_dir, tmp_path, "w-1")
    other = sqlite3.connect(tmp_path / "other.db")  # another database's WAL, still open
    other.execute("PRAGMA journal_mode=WAL")
    other.execute("CREATE TABLE t (x)")
    other.executemany("INSERT INTO t VALUES (?)", [(str(k) * 50,) for k in range(500)])
    other.commit()
    db = data_dir / "gaitplan.db"
    shutil.copy(tmp_path / "other.db-wal", db.with_name("gaitplan.db-wal"))
    other.close()
    db.unlink()
    assert main(["restore", str(backup), "--data-dir", str(data_dir), "--no-erasures-since"]) == 0
    with contextlib.closing(sqlite3.connect(db)) as c:
        assert c.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert [p.name for p in data_dir.iterdir() if p.name.endswith("-wal") and "replaced" in p.name]


KILLED_ERASURE = """
import os, sys
from service.erasure import erase_rows
from service.models import Erasure
from service.storage import session_scope
with session_scope(sys.argv[1]) as s:  # erase_patient's commit, before its checkpoint
    erase_rows(s, "clinic-a", sys.argv[2])
    s.add(Erasure(tenant_id="clinic-a", patient_id=sys.argv[2]))
os._exit(0)  # killed then: the erasure is in the WAL only
"""


def test_an_erasure_still_in_the_wal_of_a_killed_service_is_replayed(data_dir, tmp_path):
    backup = _backed_up(data_dir, tmp_path, "wal-1")
    url = _url(data_dir)
    subprocess.run([sys.executable, "-c", KILLED_ERASURE, url, "wal-1"], check=True, env={**os.environ})
    assert (data_dir / "gaitplan.db-wal").stat().st_size > 0
    with contextlib.closing(sqlite3.connect(f"file:{data_dir / 'gaitplan.db'}?mode=ro&immutable=1", uri=True)) as c:
        assert c.execute("SELECT count(*) FROM erasures").fetchone()[0] == 0  # not in the file itself
    assert main(["restore", str(backup), "--data-dir", str(data_dir)]) == 0
    assert _patients(url) == set()
    # a second restore within the same second moves the first one's database aside too, never over it
    assert main(["restore", str(backup), "--data-dir", str(data_dir)]) == 0
    assert len([p for p in data_dir.iterdir() if p.name.startswith("gaitplan.db.replaced-")
                and not p.name.endswith(("-wal", "-shm"))]) == 2


def test_several_entries_for_one_pseudonym_erase_it_once_and_say_so(data_dir, tmp_path, capsys):
    from service.erasure_ledger import LedgerEntry, replay

    url = _url(data_dir)
    with Clinic(url) as a:
        a.register("twice")
    with session_scope(url) as s:
        made = utc(s.get(Patient, ("clinic-a", "twice")).created_at)
    later = made + dt.timedelta(hours=1)
    done = replay(url, [LedgerEntry(tenant="clinic-a", patient_id="twice", erased_at=made + dt.timedelta(minutes=1),
                                    patient_created_at=made),
                        LedgerEntry(tenant="clinic-a", patient_id="twice", erased_at=later + dt.timedelta(minutes=1),
                                    patient_created_at=later)])
    assert [e.patient_created_at for e in done.erased] == [made] and done.kept_newer == [] and done.recorded == 2
    # the ledger's own rows may carry a host's clock ahead of this one: they are read all the same
    with session_scope(url) as s:
        s.add(Erasure(tenant_id="clinic-a", patient_id="ahead", erased_at=dt.datetime.now(dt.UTC),
                      patient_created_at=dt.datetime.now(dt.UTC) + dt.timedelta(hours=2)))
    assert main(["erasures", "--json", "--data-dir", str(data_dir)]) == 0
    assert "ahead" in capsys.readouterr().out


def _created_at(url: str, pid: str, when: dt.datetime) -> None:
    """The registration's time as another host's clock gave it."""
    with session_scope(url) as s:
        s.get(Patient, ("clinic-a", pid)).created_at = when


def test_the_erased_registration_is_found_whatever_the_hosts_clocks(data_dir, tmp_path, capsys):
    """Registered on a host 5 min ahead, erased on one that is right, registered again on it: the
    first registration goes, the second stays."""
    url = _url(data_dir)
    ahead = dt.datetime.now(dt.UTC) + dt.timedelta(minutes=5)
    with Clinic(url) as a:
        a.register("skew-1")
        _created_at(url, "skew-1", ahead)
        before = tmp_path / "before.db"
        assert main(["backup", str(before), "--data-dir", str(data_dir)]) == 0
        a.erase("skew-1")
        a.register("skew-1")  # a new child under the pseudonym, on the right clock: earlier than `ahead`
        after = tmp_path / "after.db"
        assert main(["backup", str(after), "--data-dir", str(data_dir)]) == 0
    engine_for(url).dispose()
    assert main(["restore", str(before), "--data-dir", str(data_dir)]) == 0
    assert _patients(url) == set()
    engine_for(url).dispose()
    capsys.readouterr()
    assert main(["restore", str(after), "--data-dir", str(data_dir)]) == 0
    assert "kept clinic-a/skew-1: registered again" in capsys.readouterr().out
    assert _patients(url) == {("clinic-a", "skew-1")}


def test_bad_backups_sources_and_destinations_are_refused_naming_them(data_dir, tmp_path, capsys):
    not_db = tmp_path / "notes.txt"
    not_db.write_text("monday's backup\n")
    other_app = tmp_path / "other-app.db"
    with contextlib.closing(sqlite3.connect(other_app)) as c:
        c.execute("CREATE TABLE foo (x)")
    newer = tmp_path / "newer-schema.db"
    assert main(["backup", str(newer), "--data-dir", str(data_dir)]) == 0
    with contextlib.closing(sqlite3.connect(newer)) as c:
        c.execute("UPDATE alembic_version SET version_num = '9999'")
        c.commit()
    truncated = tmp_path / "truncated.db"
    truncated.write_bytes(newer.read_bytes()[:5000])
    dangling = tmp_path / "dangling.db"
    dangling.symlink_to(tmp_path / "nowhere" / "x.db")
    exports = {}
    for name, entry in (("when", {"erased_at": "yesterday"}), ("future", {"erased_at": "2099-01-01T00:00:00Z"}),
                        ("who", {"patient_id": "Jane Doe"}), ("clinic", {"tenant": ""})):
        exports[name] = tmp_path / f"{name}.json"
        exports[name].write_text(json.dumps([{"tenant": "clinic-a", "patient_id": "p",
                                              "erased_at": "2026-12-01T10:00:00Z", **entry}]))
    (data_dir / ".old.db.reading-99999").write_bytes(b"a killed replay's copy")
    before = (data_dir / "gaitplan.db").read_bytes()
    for argv, words in (
        (["restore", str(tmp_path / "missing.db")], "BACKUP: "),
        (["restore", str(not_db)], "not a SQLite database"),
        (["restore", str(other_app)], "not gaitplan's"),
        (["restore", str(newer)], "its schema is not one this gaitplan knows"),
        (["restore", str(truncated)], "cannot be copied"),
        (["restore", str(newer), "--erasures-from", str(exports["when"])], "0.erased_at"),
        (["restore", str(newer), "--erasures-from", str(exports["future"])], "lies in the future"),
        (["erasures", "--replay", str(exports["who"])], "0.patient_id"),
        (["erasures", "--replay", str(exports["clinic"])], "0.tenant"),
        (["erasures", "--replay", "postgresql+psycopg://postgres@127.0.0.1:5432/no_such_db_gp"], "no ledger"),
        (["backup", str(not_db)], "DEST: "),
        (["backup", str(dangling)], "DEST: "),
        (["backup", str(tmp_path / "no-such-dir" / "b.db")], "DEST: "),
        (["erasures", "--replay", str(not_db)], "not a SQLite database, and not a ledger"),
    ):
        assert main([*argv, "--data-dir", str(data_dir)]) == 2, argv
        assert words in capsys.readouterr().err, argv
    assert not_db.read_text() == "monday's backup\n"
    assert not [p for p in data_dir.iterdir() if "replaced" in p.name or "restoring" in p.name
                or ".reading-" in p.name], list(data_dir.iterdir())
    assert (data_dir / "gaitplan.db").read_bytes() == before


def test_backups_are_only_read_whatever_their_names(data_dir, tmp_path):
    """'#' and '%' in a path are not a URI's; a WAL-mode backup (sqlite3 .backup) is read without a
    -wal or -shm written beside it, and its bytes stay as they were."""
    url = _url(data_dir)
    with Clinic(url) as a:
        a.register("h-1")
        odd = tmp_path / "h#1 %41.db"
        assert main(["backup", str(odd), "--data-dir", str(data_dir)]) == 0
        a.register("h-2")
    with contextlib.closing(sqlite3.connect(odd)) as c:
        c.execute("PRAGMA journal_mode=WAL")
    sha = hashlib.sha256(odd.read_bytes()).hexdigest()
    engine_for(url).dispose()
    assert main(["erasures", "--replay", f"sqlite:///{odd}", "--data-dir", str(data_dir)]) == 0
    assert main(["restore", str(odd), "--data-dir", str(data_dir)]) == 0
    assert _patients(url) == {("clinic-a", "h-1")}
    assert hashlib.sha256(odd.read_bytes()).hexdigest() == sha
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("h#1")) == [odd.name]


def test_no_restore_while_any_process_of_the_service_holds_the_lock(data_dir, tmp_path, capsys):
    """serve shares the lock with every process it starts: an API process or worker that outlives a
    killed serve still holds it."""
    backup = tmp_path / "b.db"
    assert main(["backup", str(backup), "--data-dir", str(data_dir)]) == 0
    path = lock_path(data_dir, _url(data_dir))
    assert path == lock_path(tmp_path / "another-data-dir", _url(data_dir))  # one database, one lock
    fd = lock(path, "serving", exclusive=False)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"], pass_fds=(fd,))
    try:
        os.close(fd)  # serve is gone; its child lives
        with pytest.raises(DataDirBusy):
            lock(path, "a test", exclusive=True)
        assert main(["restore", str(backup), "--data-dir", str(data_dir)]) == 1
        assert "held by a running `gaitplan serve` or one of its processes" in capsys.readouterr().err
        os.close(lock(path, "serving again", exclusive=False))  # a serve started meanwhile shares it
    finally:
        child.kill()
        child.wait()
    assert main(["restore", str(backup), "--data-dir", str(data_dir)]) == 0


@pytest.mark.parametrize("kind", ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def test_erasures_replay_onto_any_database(kind, tmp_path_factory, tmp_path, monkeypatch, capsys):
    """Postgres is restored with pg_restore; `gaitplan erasures --replay` then erases there what an
    export of the ledger made before records, and the export's times may carry any offset."""
    url = fresh_database(kind, tmp_path_factory)
    try:
        with Clinic(url) as clinic:
            clinic.register("r-1")
            clinic.register("r-2")
            with session_scope(url) as s:
                kept = {c.name: getattr(s.get(Patient, ("clinic-a", "r-1")), c.name)
                        for c in Patient.__table__.columns}
            clinic.erase("r-1")
        monkeypatch.setenv("DATABASE_URL", url)
        capsys.readouterr()
        assert main(["erasures", "--json", "--data-dir", str(tmp_path / "d")]) == 0
        entries = json.loads(capsys.readouterr().out)
        at = dt.datetime.fromisoformat(entries[0]["erased_at"])
        entries[0]["erased_at"] = at.astimezone(dt.timezone(dt.timedelta(hours=2))).isoformat()
        export = tmp_path / "erasures.json"
        export.write_text(json.dumps(entries))
        with session_scope(url) as s:  # pg_restore of a dump taken before the erasure
            s.add(Patient(**kept))
        assert main(["erasures", "--replay", str(export), "--data-dir", str(tmp_path / "d")]) == 0
        assert "1 patients erased again, 0 added to the ledger" in capsys.readouterr().out
        assert _patients(url) == {("clinic-a", "r-2")}
        assert main(["erasures", "--replay", str(export), "--data-dir", str(tmp_path / "d")]) == 0
        assert "0 patients erased again, 0 added" in capsys.readouterr().out  # replaying twice changes nothing
        with session_scope(url) as s:
            assert [utc(t) for t in s.scalars(select(Erasure.erased_at))] == [at]
    finally:
        if kind == "postgres":
            reset_postgres(url)


def migrated_to(tmp_path: Path, revision: str) -> tuple[str, Config]:
    """A new SQLite database at an older ``revision``, and the Alembic config to migrate it on."""
    url = f"sqlite:///{tmp_path / 'old.db'}"
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", url)
    command.upgrade(cfg, revision)
    return url, cfg


def test_the_migration_copies_the_erasures_the_audit_log_recorded_before_the_ledger(tmp_path):
    url, cfg = migrated_to(tmp_path, "0009")
    at = dt.datetime(2026, 11, 3, 9, 30, tzinfo=dt.UTC)
    with engine_for(url).begin() as c:
        c.execute(insert(Tenant), [{"id": "clinic-a", "created_at": at}])
        rows = [{"tenant_id": "clinic-a", "key_id": 1, "action": a, "route": r, "resource_ids": {"patient_id": p},
                 "status": st, "at": at} for a, r, p, st in (
                     ("delete", "/patients/{patient_id}", "gone", 204),
                     ("delete", "/patients/{patient_id}", "busy", 409),
                     ("read", "/patients/{patient_id}", "read", 200),
                     ("delete", "/patients/{patient_id}/gaits/{gait_id}", "gait", 204))]
        c.execute(insert(AuditEvent), rows)
    command.upgrade(cfg, "head")
    with session_scope(url) as s:
        got = s.execute(select(Erasure.tenant_id, Erasure.patient_id, Erasure.erased_at)).all()
    assert [(t, p, e.replace(tzinfo=dt.UTC)) for t, p, e in got] == [("clinic-a", "gone", at)]


def test_the_migration_to_autoincrement_keeps_every_solution_and_key_and_never_gives_an_id_again(tmp_path):
    """Solutions 1–3 kept; solution 7, read once (the audit log says so), was erased before the
    upgrade: a new solution's id lies past 7, as past 3, by the migration's margin."""
    url, cfg = migrated_to(tmp_path, "0011")
    at = dt.datetime(2026, 12, 1, 9, 30, tzinfo=dt.UTC)
    solutions = [{"tenant_id": "clinic-a", "patient_id": "kid", "family": "f", "p": [i], "p_key": str(i),
                  "objective": 0.1 * i, "data": "{}", "created_at": at} for i in (1, 2, 3)]
    with engine_for(url).begin() as c:
        c.execute(insert(Tenant), [{"id": "clinic-a", "created_at": at}])
        c.execute(insert(ApiKey), [{"tenant_id": "clinic-a", "key_hash": "a" * 64, "prefix": "gp_a", "created_at": at}])
        c.execute(insert(Solution), solutions)
        c.execute(insert(AuditEvent), [{"tenant_id": "clinic-a", "key_id": 1, "action": "read", "status": 200,
                                        "route": "/solutions/{solution_id}", "resource_ids": {"solution_id": "7"},
                                        "at": at}])
    command.upgrade(cfg, "head")
    with engine_for(url).begin() as c:
        assert c.execute(select(Solution.id, Solution.p_key)).all() == [(1, "1"), (2, "2"), (3, "3")]
        assert c.execute(select(func.count()).select_from(ApiKey)).scalar() == 1
        c.execute(Solution.__table__.delete().where(Solution.id == 3))
        c.execute(insert(Solution), [solutions[2]])
        assert c.execute(select(func.max(Solution.id))).scalar() > 7 + 1000
    with pytest.raises(IntegrityError), engine_for(url).begin() as c:
        c.execute(insert(Solution), [solutions[0]])
    con = sqlite3.connect(tmp_path / "old.db")
    indexes = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'index'")}
    con.close()
    assert {f"ix_solutions_{c}" for c in ("tenant_id", "patient_id", "family", "topology")} <= indexes
    command.downgrade(cfg, "0011")
    with engine_for(url).begin() as c:
        assert c.execute(select(func.count()).select_from(Solution)).scalar() == 3


def test_the_migration_forgets_every_stored_upload_name(tmp_path):
    """A gait stored before 0013 with the lab's file name, in its row and in a job's copies: after
    it, the name is in no column of the database, and the sources name the upload's SHA-256."""
    from .gait_files import synthetic

    url, cfg = migrated_to(tmp_path, "0012")
    at = dt.datetime(2026, 12, 1, 9, 30, tzinfo=dt.UTC)
    data = {**synthetic().to_dict(), "source": "Doe_Jane_walk01.c3d: C3D at 100 Hz, hip_flexion_left, angles in deg"}
    sha = "3f2a9c1b7d4e" + "0" * 52
    with engine_for(url).begin() as c:
        c.execute(insert(Tenant), [{"id": "clinic-a", "created_at": at}])
        c.execute(text("INSERT INTO gaits (id, tenant_id, patient_id, filename, format, sha256, data, summary, "
                       "created_at) VALUES ('g1', 'clinic-a', 'kid', 'Doe_Jane_walk01.c3d', 'c3d', :sha, :data, "
                       ":summary, :at)"), {"sha": sha, "data": json.dumps(data), "at": at,
                                           "summary": json.dumps({"source": data["source"], "samples": 3})})
        later = {"model": {}, "calibrated_to": {"job_id": "j1", "gait": data, "rms_deg": {}},
                 "shown_gait": {**data, "source": "Doe: OpenSim storage, walk.mot: OpenSim storage, knee_angle_l"}}
        first = {"model": {}, "gait": data, "shown_gait": data, "shown_gait_id": "g1"}
        for jid, gait_id, request in (("j1", "g1", first), ("j2", None, later)):
            c.execute(text("INSERT INTO jobs (id, tenant_id, type, patient_id, gait_id, request, state, progress, "
                           "request_hash, attempts, cancel_requested, created_at) VALUES (:id, 'clinic-a', "
                           "'calibrate', 'kid', :gait, :request, 'succeeded', '{}', 'h', 0, 0, :at)"),
                      {"id": jid, "gait": gait_id, "request": json.dumps(request), "at": at})
    command.upgrade(cfg, "head")
    for f in (tmp_path / "old.db", tmp_path / "old.db-wal"):  # the files' bytes: free pages and old cells too
        assert not f.exists() or b"Doe" not in f.read_bytes(), f
    with engine_for(url).begin() as c:
        source = json.loads(c.execute(text("SELECT data FROM gaits")).scalar())["source"]
        request, later = (json.loads(v) for v in c.execute(text("SELECT request FROM jobs ORDER BY id")).scalars())
    assert source == "upload 3f2a9c1b7d4e: C3D at 100 Hz, hip_flexion_left, angles in deg"
    assert request["gait"]["source"] == request["shown_gait"]["source"] == source
    assert later["calibrated_to"]["gait"]["source"] == source  # the copy a calibrated model's later jobs carry
    assert later["shown_gait"]["source"] == "upload: OpenSim storage, knee_angle_l"  # a name with the readers' words
