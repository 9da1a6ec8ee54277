"""solutions and api_keys: AUTOINCREMENT on SQLite, so that an id is never given again

Without it SQLite gives a new row the largest id + 1: after an erasure removed the newest
solutions, the next child's gait was stored under an old /solutions/{id} link's id. Postgres's
sequences never reuse an id: nothing to do there.

Ids given before this migration and erased since are not all known (a job's listing of its
solutions is not audited id by id): the counter starts past the largest id the table or the audit
log names, by ``SEED_MARGIN`` (a new database's at 1).

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-25 03:40:00
"""

from __future__ import annotations

import json

import sqlalchemy as sa
from alembic import op

revision = '0012'
down_revision = '0011'
branch_labels = None
depends_on = None

TABLES = {'solutions': 'solution_id', 'api_keys': 'key_id'}
"""Each table and the name its ids have in the audit log's ``resource_ids``."""
MAX_ID = 2**31 - 1
"""The largest id the API takes in a path (``SolutionId``): audit entries past it were never ids."""
SEED_MARGIN = 100_000
"""How far past the largest known id the counter starts (ids given, then erased, before 0012)."""


def _recreate(autoincrement: bool) -> None:
    if op.get_bind().dialect.name != 'sqlite':
        return
    for table in TABLES:
        with op.batch_alter_table(table, recreate='always', table_kwargs={'sqlite_autoincrement': autoincrement}):
            pass


def _largest_known(table: str, audit_name: str) -> int:
    bind = op.get_bind()
    largest = bind.execute(sa.text(f"SELECT MAX(id) FROM {table}")).scalar() or 0
    # Only answered requests (a 422's path may hold any number) and ids the API could give.
    for (ids,) in bind.execute(sa.text("SELECT resource_ids FROM audit_log WHERE status >= 200 AND status < 300")):
        d = ids if isinstance(ids, dict) else json.loads(ids) if isinstance(ids, str) else {}
        v = str(d.get(audit_name, "")) if isinstance(d, dict) else ""
        if v.isascii() and v.isdecimal() and int(v) <= MAX_ID:
            largest = max(largest, int(v))
    if table == 'api_keys':
        keys = bind.execute(sa.text("SELECT MAX(key_id) FROM audit_log WHERE key_id <= :m"), {"m": MAX_ID}).scalar()
        largest = max(largest, keys or 0)
    return int(largest)


def upgrade() -> None:
    _recreate(True)
    bind = op.get_bind()
    if bind.dialect.name != 'sqlite':
        return
    for table, audit_name in TABLES.items():
        largest = _largest_known(table, audit_name)
        if not largest:  # a new database: no id was ever given
            continue
        seq = largest + SEED_MARGIN
        bind.execute(sa.text("DELETE FROM sqlite_sequence WHERE name = :t"), {"t": table})
        bind.execute(sa.text("INSERT INTO sqlite_sequence (name, seq) VALUES (:t, :s)"), {"t": table, "s": seq})


def downgrade() -> None:
    _recreate(False)
