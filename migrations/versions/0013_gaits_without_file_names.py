"""gaits: the uploaded file's name is not kept (a lab's file names may name the child)

The column is emptied, then dropped (Postgres keeps a dropped column's bytes in its live rows; the
emptied rows' old versions stay until autovacuum frees their space for later rows to overwrite, as
an erasure's: docs/operations.md; SQLite's are overwritten, migrations/env.py), and every stored copy of a gait
(the row's data and summary; in a job's request its calibration gait, the gait shown beside its
model and the gait its model was calibrated to, wherever a gait's JSON form lies) has its source's
leading file name replaced by 'upload <the first 12 digits of its SHA-256>', the name the service
gives an upload since.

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

FORMATS = re.compile(r"^.*: (?=(C3D at|CSV,|OpenSim storage,))", re.S)
"""A source's file name: everything before the last of the readers' words (solver/measured)."""


RENAMED = re.compile(r"^upload( [0-9a-f]{12})?: ")


def renamed(source: Any, sha256: str | None) -> Any:
    if not isinstance(source, str) or RENAMED.match(source):
        return source
    return FORMATS.sub(f"upload {sha256[:12]}: " if sha256 else "upload: ", source, count=1)


def _is_gait(d: dict[str, Any]) -> bool:
    return {"t", "angles", "events", "source"} <= d.keys()


def _renamed_gaits(d: Any, sha256: str | None) -> Any:
    """``d`` with every gait's JSON form in it renamed (``sha256``: of the gait it is a copy of, if known)."""
    if isinstance(d, dict):
        if _is_gait(d):
            return {**d, "source": renamed(d["source"], sha256)}
        return {k: _renamed_gaits(v, sha256) for k, v in d.items()}
    if isinstance(d, list):
        return [_renamed_gaits(v, sha256) for v in d]
    return d


def upgrade() -> None:
    bind = op.get_bind()
    gaits = sa.table('gaits', sa.column('id', sa.String), sa.column('sha256', sa.String),
                     sa.column('filename', sa.String), sa.column('data', sa.JSON), sa.column('summary', sa.JSON))
    jobs = sa.table('jobs', sa.column('id', sa.String), sa.column('gait_id', sa.String),
                    sa.column('request', sa.JSON))
    sha = {gid: h for gid, h in bind.execute(sa.select(gaits.c.id, gaits.c.sha256))}
    for gid, data, summary in bind.execute(sa.select(gaits.c.id, gaits.c.data, gaits.c.summary)).all():
        bind.execute(gaits.update().where(gaits.c.id == gid).values(
            filename='', data=_renamed_gaits(data, sha[gid]),
            summary={**summary, "source": renamed(summary["source"], sha[gid])}
            if isinstance(summary, dict) and "source" in summary else summary))
    rows = bind.execute(sa.select(jobs.c.id, jobs.c.gait_id, jobs.c.request)).all()
    gait_of_job = {jid: gait_id for jid, gait_id, _ in rows}
    for jid, gait_id, request in rows:
        if not isinstance(request, dict):
            continue
        # Each copy renamed with its row's hash where that is known: the request's own gait (a
        # calibration's), the one shown beside the model, the one the model was calibrated to
        # (that calibration job's gait); then any other copy, without one.
        new = dict(request)
        for key, gid in (("gait", gait_id), ("shown_gait", request.get("shown_gait_id"))):
            if key in new:
                new[key] = _renamed_gaits(new[key], sha.get(gid or ""))
        if isinstance(new.get("calibrated_to"), dict):
            of = gait_of_job.get(new["calibrated_to"].get("job_id"))
            new["calibrated_to"] = _renamed_gaits(new["calibrated_to"], sha.get(of or ""))
        new = _renamed_gaits(new, None)
        if new != request:
            bind.execute(jobs.update().where(jobs.c.id == jid).values(request=new))
    with op.batch_alter_table('gaits') as b:
        b.drop_column('filename')


def downgrade() -> None:
    with op.batch_alter_table('gaits') as b:
        b.add_column(sa.Column('filename', sa.String(length=100), nullable=False, server_default=''))
