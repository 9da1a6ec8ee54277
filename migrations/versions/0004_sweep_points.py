"""sweep points: the claims and answers of a sweep that fans out

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-14 04:40:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('sweep_points',
    sa.Column('job_id', sa.String(length=36), nullable=False),
    sa.Column('point', sa.Integer(), nullable=False),
    sa.Column('part', sa.Integer(), nullable=True),
    sa.Column('state', sa.String(length=16), nullable=False),
    sa.Column('result', sa.JSON(), nullable=True),
    sa.ForeignKeyConstraint(['job_id'], ['jobs.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('job_id', 'point')
    )


def downgrade() -> None:
    op.drop_table('sweep_points')
