"""jobs and parts: a lease (heartbeat and owner) that the reaper checks

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-17 03:25:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0007'
down_revision = '0006'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('jobs') as b:
        b.add_column(sa.Column('heartbeat_at', sa.DateTime(timezone=True), nullable=True))
        b.add_column(sa.Column('lease_owner', sa.String(length=128), nullable=True))
        b.create_index('ix_jobs_heartbeat_at', ['heartbeat_at'])
    with op.batch_alter_table('job_parts') as b:
        b.add_column(sa.Column('heartbeat_at', sa.DateTime(timezone=True), nullable=True))
        b.add_column(sa.Column('lease_owner', sa.String(length=128), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('job_parts') as b:
        b.drop_column('lease_owner')
        b.drop_column('heartbeat_at')
    with op.batch_alter_table('jobs') as b:
        b.drop_index('ix_jobs_heartbeat_at')
        b.drop_column('lease_owner')
        b.drop_column('heartbeat_at')
