"""solutions and api_keys: AUTOINCREMENT on SQLite, so that an id is never given again

Without it SQLite gives a new row the largest id + 1: after an erasure removed the newest
solutions, the next child's gait was stored under an old /solutions/{id} link's id. Postgres's
sequences never reuse an id: nothing to do there.

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-25 03:40:00
"""

from __future__ import annotations

from alembic import op

revision = '0012'
down_revision = '0011'
branch_labels = None
depends_on = None

TABLES = ('solutions', 'api_keys')


def _recreate(autoincrement: bool) -> None:
    if op.get_bind().dialect.name != 'sqlite':
        return
    for table in TABLES:
        with op.batch_alter_table(table, recreate='always', table_kwargs={'sqlite_autoincrement': autoincrement}):
            pass


def upgrade() -> None:
    _recreate(True)


def downgrade() -> None:
    _recreate(False)
