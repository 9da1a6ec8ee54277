"""Erasing a patient: everything derived from it, in one transaction.

SQLite runs with ``secure_delete`` (service/storage.py), so erased rows are overwritten in the
file, not only unlinked; on Postgres the rows are gone at once and their space is reclaimed by
autovacuum. The audit log keeps its rows (who did what, when, to which pseudonym): it is the
record of the erasure itself and holds no clinical data. The ledger of erasures (``Erasure``)
keeps which pseudonym was erased when, for a restore to replay (service/erasure_ledger.py)."""

from __future__ import annotations

import logging
import time

from fastapi import HTTPException
from sqlalchemy import delete, or_, select, text
from sqlalchemy.orm import Session

from .lifecycle import ACTIVE
from .models import (
    Erasure,
    GridPoint,
    Intervention,
    Job,
    JobPart,
    JobSolution,
    MeasuredGaitRow,
    Patient,
    PatientVersion,
    Solution,
)
from .storage import rowcount

log = logging.getLogger("gaitplan.erasure")


def erase_patient(s: Session, tenant: str, patient_id: str) -> dict[str, int]:
    """Delete the patient and all it owns (exam, model versions, measured gaits, jobs, …) and
    record the erasure in the ledger; the number of rows of each kind. 409 if one of its jobs is
    queued or running (cancel it first). The patient's row is locked first (Postgres), so a job
    submitted meanwhile either waits and is erased with it or finds no patient."""
    created = s.scalar(select(Patient.created_at).where(Patient.tenant_id == tenant, Patient.id == patient_id)
                       .with_for_update())
    if created is None:  # erased by a request that came at the same moment
        raise HTTPException(404, f"patient {patient_id!r} not found")
    active = s.scalar(select(Job.id).where(Job.tenant_id == tenant, Job.patient_id == patient_id,
                                           Job.state.in_(ACTIVE)).limit(1))
    if active:
        raise HTTPException(409, f"patient {patient_id!r} has an active job {active}; cancel it first "
                                 f"(DELETE /jobs/{active})")
    counts = erase_rows(s, tenant, patient_id)
    s.add(Erasure(tenant_id=tenant, patient_id=patient_id, patient_created_at=created))
    s.commit()
    forget_pages(s, f"erasure of {tenant}/{patient_id}")
    return counts


def erase_rows(s: Session, tenant: str, patient_id: str) -> dict[str, int]:
    """Delete every row of the patient, its jobs whatever their state included, in the session's
    transaction (the caller commits); the number of rows of each kind."""
    jobs = select(Job.id).where(Job.tenant_id == tenant, Job.patient_id == patient_id).scalar_subquery()
    solutions = select(Solution.id).where(Solution.tenant_id == tenant,
                                          Solution.patient_id == patient_id).scalar_subquery()
    counts = {}
    for name, stmt in (
        ("links", delete(JobSolution).where(or_(JobSolution.job_id.in_(jobs), JobSolution.solution_id.in_(solutions)))),
        ("grid points", delete(GridPoint).where(GridPoint.job_id.in_(jobs))),
        ("parts", delete(JobPart).where(JobPart.job_id.in_(jobs))),
        ("solutions", delete(Solution).where(Solution.tenant_id == tenant, Solution.patient_id == patient_id)),
        ("jobs", delete(Job).where(Job.tenant_id == tenant, Job.patient_id == patient_id)),
        ("interventions", delete(Intervention).where(Intervention.tenant_id == tenant,
                                                     Intervention.patient_id == patient_id)),
        ("measured gaits", delete(MeasuredGaitRow).where(MeasuredGaitRow.tenant_id == tenant,
                                                         MeasuredGaitRow.patient_id == patient_id)),
        ("model versions", delete(PatientVersion).where(PatientVersion.tenant_id == tenant,
                                                        PatientVersion.patient_id == patient_id)),
        ("patients", delete(Patient).where(Patient.tenant_id == tenant, Patient.id == patient_id)),
    ):
        counts[name] = rowcount(s.execute(stmt.execution_options(synchronize_session=False)))
    return counts


def forget_pages(s: Session, what: str) -> None:
    """After a committed delete of clinical rows: on SQLite, the old page images in the WAL go too
    (secure_delete has zeroed the database file's); Postgres reuses its pages at its own pace."""
    if s.get_bind().dialect.name != "sqlite":
        return
    for _ in range(20):
        busy = s.execute(text("PRAGMA wal_checkpoint(TRUNCATE)")).first()
        if busy is None or busy[0] == 0:
            return
        time.sleep(0.05)  # a reader holds an old snapshot: its pages go once it lets go
    log.warning("%s: the WAL could not be truncated yet; its pages are overwritten at the next checkpoint", what)
