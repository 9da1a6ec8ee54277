"""solutions: the topology family and the patient vector θ, for warm starts across patients

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-15 08:50:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0005'
down_revision = '0004'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('solutions') as b:
        b.add_column(sa.Column('topology', sa.String(length=64), nullable=True))
        b.add_column(sa.Column('theta', sa.JSON(), nullable=True))
        b.create_index('ix_solutions_topology', ['topology'])


def downgrade() -> None:
    with op.batch_alter_table('solutions') as b:
        b.drop_index('ix_solutions_topology')
        b.drop_column('theta')
        b.drop_column('topology')
