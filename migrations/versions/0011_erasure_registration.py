"""the ledger of erasures names the registration erased (its created_at)

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-24 23:00:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0011'
down_revision = '0010'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('erasures') as b:
        b.add_column(sa.Column('patient_created_at', sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('erasures') as b:
        b.drop_column('patient_created_at')
