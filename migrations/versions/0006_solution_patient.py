"""solutions: the patient each was solved for, so that erasing a patient erases its solutions

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17 03:20:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('solutions') as b:
        b.add_column(sa.Column('patient_id', sa.String(length=64), nullable=True))
    # Every stored solution came from a job: its patient is the first job's that linked it. A
    # solution no job links (none should exist) is a warm start nobody can be traced to: erased.
    op.execute("UPDATE solutions SET patient_id = (SELECT jobs.patient_id FROM job_solutions "
               "JOIN jobs ON jobs.id = job_solutions.job_id WHERE job_solutions.solution_id = solutions.id "
               "ORDER BY jobs.created_at LIMIT 1)")
    op.execute("DELETE FROM solutions WHERE patient_id IS NULL")
    with op.batch_alter_table('solutions') as b:
        b.alter_column('patient_id', existing_type=sa.String(length=64), nullable=False)
        b.create_index('ix_solutions_patient_id', ['patient_id'])
        b.drop_constraint('uq_solutions_point', type_='unique')
        b.create_unique_constraint('uq_solutions_point', ['tenant_id', 'patient_id', 'family', 'p_key'])


def downgrade() -> None:
    with op.batch_alter_table('solutions') as b:
        b.drop_constraint('uq_solutions_point', type_='unique')
        b.create_unique_constraint('uq_solutions_point', ['tenant_id', 'family', 'p_key'])
        b.drop_index('ix_solutions_patient_id')
        b.drop_column('patient_id')
