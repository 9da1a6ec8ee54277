"""gaits: the uploaded file's name is not kept (a lab's file names may name the child)

The column goes, and every stored copy of a gait (the row's data and summary, a job's calibration
gait and the gait shown beside its model) has its source's leading file name replaced by
'upload <the first 12 digits of its SHA-256>', the name the service gives an upload since.

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-25 04:05:00
"""

from __future__ import annotations

import re
from typing import Any

import sqlalchemy as sa
from alembic import op

revision = '0013'
down_revision = '0012'
branch_labels = None
depends_on = None

FORMATS = re.compile(r"^.*?: (?=(C3D at|CSV,|OpenSim storage,))", re.S)
"""A source's file name: everything before the reader's words (solver/measured)."""


def renamed(source: Any, sha256: str | None) -> Any:
    if not isinstance(source, str):
        return source
    return FORMATS.sub(f"upload {sha256[:12]}: " if sha256 else "upload: ", source, count=1)


def _with_source(d: Any, sha256: str | None) -> Any:
    if isinstance(d, dict) and "source" in d:
        return {**d, "source": renamed(d["source"], sha256)}
    return d


def upgrade() -> None:
    bind = op.get_bind()
    gaits = sa.table('gaits', sa.column('id', sa.String), sa.column('sha256', sa.String),
                     sa.column('data', sa.JSON), sa.column('summary', sa.JSON))
    jobs = sa.table('jobs', sa.column('id', sa.String), sa.column('gait_id', sa.String),
                    sa.column('request', sa.JSON))
    sha = {gid: h for gid, h in bind.execute(sa.select(gaits.c.id, gaits.c.sha256))}
    for gid, data, summary in bind.execute(sa.select(gaits.c.id, gaits.c.data, gaits.c.summary)).all():
        bind.execute(gaits.update().where(gaits.c.id == gid).values(
            data=_with_source(data, sha[gid]), summary=_with_source(summary, sha[gid])))
    for jid, gait_id, request in bind.execute(sa.select(jobs.c.id, jobs.c.gait_id, jobs.c.request)).all():
        if not isinstance(request, dict) or not (request.get('gait') or request.get('shown_gait')):
            continue
        new = dict(request)
        if new.get('gait'):
            new['gait'] = _with_source(new['gait'], sha.get(gait_id or ""))
        if new.get('shown_gait'):
            new['shown_gait'] = _with_source(new['shown_gait'], sha.get(new.get('shown_gait_id') or ""))
        bind.execute(jobs.update().where(jobs.c.id == jid).values(request=new))
    with op.batch_alter_table('gaits') as b:
        b.drop_column('filename')


def downgrade() -> None:
    with op.batch_alter_table('gaits') as b:
        b.add_column(sa.Column('filename', sa.String(length=100), nullable=False, server_default=''))
