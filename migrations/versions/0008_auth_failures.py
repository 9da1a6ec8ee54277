"""auth failures: requests refused for their credentials

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-17 03:30:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0008'
down_revision = '0007'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('auth_failures',
    sa.Column('id', sa.Integer(), autoincrement=True, nullable=False),
    sa.Column('client', sa.String(length=64), nullable=False),
    sa.Column('method', sa.String(length=8), nullable=False),
    sa.Column('path', sa.String(length=200), nullable=False),
    sa.Column('reason', sa.String(length=64), nullable=False),
    sa.Column('tenant_id', sa.String(length=64), nullable=True),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id')
    )
    op.create_index('ix_auth_failures_client', 'auth_failures', ['client'])
    op.create_index('ix_auth_failures_at', 'auth_failures', ['at'])


def downgrade() -> None:
    op.drop_index('ix_auth_failures_at', 'auth_failures')
    op.drop_index('ix_auth_failures_client', 'auth_failures')
    op.drop_table('auth_failures')
