"""audit log, admin keys, per-tenant limits

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-13 16:45:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column('tenants', sa.Column('limits', sa.JSON(), nullable=True))
    op.add_column('api_keys', sa.Column('admin', sa.Boolean(), nullable=False, server_default=sa.false()))
    op.create_table(
        'audit_log',
        sa.Column('id', sa.Integer(), autoincrement=True, nullable=False),
        sa.Column('tenant_id', sa.String(length=64), nullable=False),
        sa.Column('key_id', sa.Integer(), nullable=False),
        sa.Column('action', sa.String(length=8), nullable=False),
        sa.Column('route', sa.String(length=200), nullable=False),
        sa.Column('resource_ids', sa.JSON(), nullable=False),
        sa.Column('status', sa.Integer(), nullable=False),
        sa.Column('at', sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(['tenant_id'], ['tenants.id']),
        sa.PrimaryKeyConstraint('id'),
    )
    op.create_index('ix_audit_log_tenant_id', 'audit_log', ['tenant_id'])
    op.create_index('ix_audit_log_at', 'audit_log', ['at'])


def downgrade() -> None:
    op.drop_index('ix_audit_log_at', 'audit_log')
    op.drop_index('ix_audit_log_tenant_id', 'audit_log')
    op.drop_table('audit_log')
    op.drop_column('api_keys', 'admin')
    op.drop_column('tenants', 'limits')
