"""Backups and restores that never bring an erased patient back (service/backups.py), through the
CLI as a hospital's IT runs it: ``gaitplan backup``, ``gaitplan restore``, ``gaitplan erasures``."""

from __future__ import annotations

import datetime as dt
import json
import os
import stat
from pathlib import Path

import pytest
from alembic import command
from alembic.config import Config
from fastapi.testclient import TestClient
from sqlalchemy import func, insert, select

from service.app import create_app
from service.backups import DataDirBusy, lock_data_dir
from service.cli import main
from service.models import AuditEvent, Erasure, Patient, Tenant
from service.settings import Settings
from service.storage import MIGRATIONS, create_key, engine_for, migrate, session_scope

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


def test_bad_backups_sources_and_destinations_are_refused_naming_them(data_dir, tmp_path, capsys):
    not_db = tmp_path / "notes.txt"
    not_db.write_text("monday's backup\n")
    bad_export = tmp_path / "bad.json"
    bad_export.write_text(json.dumps([{"tenant": "a", "patient_id": "p", "erased_at": "yesterday"}]))
    before = (data_dir / "gaitplan.db").read_bytes()
    for argv, words in (
        (["restore", str(tmp_path / "missing.db")], "BACKUP: "),
        (["restore", str(not_db)], "not a SQLite database"),
        (["restore", str(not_db), "--erasures-from", str(bad_export)], "0.erased_at"),
        (["backup", str(not_db)], "DEST: "),
        (["backup", str(tmp_path / "no-such-dir" / "b.db")], "DEST: "),
        (["erasures", "--replay", str(not_db)], "not a SQLite database, and not a ledger"),
    ):
        assert main([*argv, "--data-dir", str(data_dir)]) == 2, argv
        assert words in capsys.readouterr().err, argv
    assert not_db.read_text() == "monday's backup\n"
    assert not [p for p in data_dir.iterdir() if "replaced" in p.name or "restoring" in p.name]
    assert (data_dir / "gaitplan.db").read_bytes() == before


def test_no_restore_while_the_service_holds_the_data_dir(data_dir, tmp_path, capsys):
    backup = tmp_path / "b.db"
    assert main(["backup", str(backup), "--data-dir", str(data_dir)]) == 0
    fd = lock_data_dir(data_dir, "a test")
    try:
        with pytest.raises(DataDirBusy):
            lock_data_dir(data_dir, "a second")
        assert main(["restore", str(backup), "--data-dir", str(data_dir)]) == 1
        assert "in use by a running `gaitplan serve`" in capsys.readouterr().err
    finally:
        os.close(fd)
    assert main(["restore", str(backup), "--data-dir", str(data_dir)]) == 0


@pytest.mark.parametrize("kind", ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def test_erasures_replay_onto_any_database(kind, tmp_path_factory, tmp_path, monkeypatch, capsys):
    """Postgres is restored with pg_restore; `gaitplan erasures --replay` then erases there what
    another database's ledger records."""
    url = fresh_database(kind, tmp_path_factory)
    source = f"sqlite:///{tmp_path / 'source.db'}"
    migrate(source)
    try:
        with Clinic(url) as target, Clinic(source) as other:
            target.register("r-1")
            target.register("r-2")
            other.register("r-1")
            other.erase("r-1")
        monkeypatch.setenv("DATABASE_URL", url)
        assert main(["erasures", "--replay", source, "--data-dir", str(tmp_path / "d")]) == 0
        assert "1 patients erased again, 1 added to the ledger" in capsys.readouterr().out
        assert _patients(url) == {("clinic-a", "r-2")}
        assert main(["erasures", "--replay", source, "--data-dir", str(tmp_path / "d")]) == 0
        assert "0 patients erased again, 0 added" in capsys.readouterr().out  # replaying twice changes nothing
    finally:
        if kind == "postgres":
            reset_postgres(url)


def test_the_migration_copies_the_erasures_the_audit_log_recorded_before_the_ledger(tmp_path):
    url = f"sqlite:///{tmp_path / 'old.db'}"
    engine_for(url)
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", url)
    command.upgrade(cfg, "0009")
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
