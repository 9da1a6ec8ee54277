"""the ledger of erasures, replayed onto a restored backup

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-24 22:30:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0010'
down_revision = '0009'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('erasures',
    sa.Column('id', sa.Integer(), autoincrement=True, nullable=False),
    sa.Column('tenant_id', sa.String(length=64), nullable=False),
    sa.Column('patient_id', sa.String(length=64), nullable=False),
    sa.Column('erased_at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('tenant_id', 'patient_id', 'erased_at', name='uq_erasures_entry')
    )
    op.create_index('ix_erasures_erased_at', 'erasures', ['erased_at'])
    # The erasures made before the ledger existed are in the audit log: each a 204 of DELETE /patients/{id}.
    audit = sa.table('audit_log', sa.column('tenant_id', sa.String), sa.column('action', sa.String),
                     sa.column('route', sa.String), sa.column('resource_ids', sa.JSON),
                     sa.column('status', sa.Integer), sa.column('at', sa.DateTime(timezone=True)))
    erasures = sa.table('erasures', sa.column('tenant_id', sa.String), sa.column('patient_id', sa.String),
                        sa.column('erased_at', sa.DateTime(timezone=True)))
    bind = op.get_bind()
    rows = bind.execute(sa.select(audit.c.tenant_id, audit.c.resource_ids, audit.c.at).where(
        audit.c.action == 'delete', audit.c.route == '/patients/{patient_id}', audit.c.status == 204)).all()
    entries = {(t, ids['patient_id'], at) for t, ids, at in rows if isinstance(ids, dict) and ids.get('patient_id')}
    if entries:
        bind.execute(sa.insert(erasures), [{'tenant_id': t, 'patient_id': p, 'erased_at': at} for t, p, at in entries])


def downgrade() -> None:
    op.drop_index('ix_erasures_erased_at', 'erasures')
    op.drop_table('erasures')
