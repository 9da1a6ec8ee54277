"""SQLAlchemy 2 tables. Every row that holds clinical data carries its tenant (a clinic)."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import JSON, Boolean, DateTime, Float, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


def now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Tenant(Base):
    __tablename__ = "tenants"
    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now)
    limits: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    """Overrides of the service's per-tenant limits (Settings.limits), by name."""


class ApiKey(Base):
    __tablename__ = "api_keys"
    __table_args__ = {"sqlite_autoincrement": True}
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    tenant_id: Mapped[str] = mapped_column(ForeignKey("tenants.id"), index=True)
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    """SHA-256 of the key; the key itself is shown once, at creation."""
    prefix: Mapped[str] = mapped_column(String(12))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now)
    revoked: Mapped[bool] = mapped_column(Boolean, default=False)
    admin: Mapped[bool] = mapped_column(Boolean, default=False)
    """An admin key also reads its tenant's audit log and creates and revokes its keys."""


class Patient(Base):
    __tablename__ = "patients"
    tenant_id: Mapped[str] = mapped_column(ForeignKey("tenants.id"), primary_key=True)
    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    """The clinic's pseudonym; no names or birth dates are stored anywhere."""
    model: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The current pre-operative model (its latest version)."""
    exam: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    """The physical exam the model was built from (solver/model/exam.py), if it was."""
    version: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now)
    updated_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now, onupdate=now)


class PatientVersion(Base):
    """Every model the patient has had: created, updated, or calibrated to a measured gait."""

    __tablename__ = "patient_versions"
    tenant_id: Mapped[str] = mapped_column(ForeignKey("tenants.id"), primary_key=True)
    patient_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    version: Mapped[int] = mapped_column(Integer, primary_key=True)
    model: Mapped[dict[str, Any]] = mapped_column(JSON)
    source: Mapped[str] = mapped_column(String(200))
    """'exam', 'model', or 'calibration job <id> to gait <id>'."""
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now)


class MeasuredGaitRow(Base):
    """A measured gait of a patient: the sagittal angles and events read from an upload (neither the
    file nor its name is kept: a C3D's subject fields and a lab's file names may name the child)."""

    __tablename__ = "gaits"
    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    tenant_id: Mapped[str] = mapped_column(ForeignKey("tenants.id"), index=True)
    patient_id: Mapped[str] = mapped_column(String(64), index=True)
    format: Mapped[str] = mapped_column(String(8))
    sha256: Mapped[str] = mapped_column(String(64))
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    """MeasuredGait.to_dict()."""
    summary: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now)


class Intervention(Base):
    __tablename__ = "interventions"
    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    tenant_id: Mapped[str] = mapped_column(ForeignKey("tenants.id"), index=True)
    patient_id: Mapped[str] = mapped_column(String(64), index=True)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now)


class Job(Base):
    __tablename__ = "jobs"
    __table_args__ = (UniqueConstraint("tenant_id", "idempotency_key", name="uq_jobs_idempotency"),)
    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    tenant_id: Mapped[str] = mapped_column(ForeignKey("tenants.id"), index=True)
    type: Mapped[str] = mapped_column(String(32))
    patient_id: Mapped[str] = mapped_column(String(64))
    intervention_id: Mapped[str | None] = mapped_column(String(36), nullable=True)
    gait_id: Mapped[str | None] = mapped_column(String(36), nullable=True)
    """The measured gait a calibration fits."""
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The solver inputs, frozen at submission: the patient model and the intervention."""
    state: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    """A JobState (service/lifecycle.py owns every transition)."""
    progress: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    heartbeat_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True, index=True)
    """The lease: renewed by the running worker, set when queued; a stale one is requeued."""
    lease_owner: Mapped[str | None] = mapped_column(String(128), nullable=True)
    """host:pid of the process that holds the lease (a dead one on this host is taken over at once)."""
    idempotency_key: Mapped[str | None] = mapped_column(String(200), nullable=True)
    request_hash: Mapped[str] = mapped_column(String(64))
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now)
    started_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class Solution(Base):
    """A converged lower-level solution g(p): the cache of warm starts (family = OCP without p)."""

    __tablename__ = "solutions"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    tenant_id: Mapped[str] = mapped_column(ForeignKey("tenants.id"), index=True)
    patient_id: Mapped[str] = mapped_column(String(64), index=True)
    """Whose solve it is: erasing the patient erases it (its warm starts go with it)."""
    family: Mapped[str] = mapped_column(String(64), index=True)
    p: Mapped[list[Any]] = mapped_column(JSON)
    p_key: Mapped[str] = mapped_column(String(200))
    objective: Mapped[float] = mapped_column(Float)
    data: Mapped[str] = mapped_column(Text)
    """GaitSolution.to_json()."""
    topology: Mapped[str | None] = mapped_column(String(64), index=True, nullable=True)
    """The OCP graph without the patient (GaitOCP.topology_family): other patients' warm starts."""
    theta: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    """The patient vector θ it was solved with."""
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now)
    __table_args__ = (UniqueConstraint("tenant_id", "patient_id", "family", "p_key", name="uq_solutions_point"),
                      {"sqlite_autoincrement": True})
    """AUTOINCREMENT: an erased patient's solution ids are never another's (migration 0012)."""


class JobSolution(Base):
    __tablename__ = "job_solutions"
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    solution_id: Mapped[int] = mapped_column(ForeignKey("solutions.id"), primary_key=True)
    role: Mapped[str] = mapped_column(String(32), primary_key=True)
    """preop, nominal, worst, best, or solve (every converged lower-level solve of the job)."""


class JobPart(Base):
    """One piece of a job that fans out over workers (a sweep's share of the grid)."""

    __tablename__ = "job_parts"
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    part: Mapped[int] = mapped_column(Integer, primary_key=True)
    parts: Mapped[int] = mapped_column(Integer)
    state: Mapped[str] = mapped_column(String(16), default="queued")
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    heartbeat_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    lease_owner: Mapped[str | None] = mapped_column(String(128), nullable=True)
    finished_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class GridPoint(Base):
    """One point of a fanned-out sweep: which part claimed it (the claim is a conditional UPDATE,
    so two parts never solve one point) and, once solved, its answer."""

    __tablename__ = "sweep_points"
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    point: Mapped[int] = mapped_column(Integer, primary_key=True)
    """Position in the walk of the grid (Box.grid order)."""
    part: Mapped[int | None] = mapped_column(Integer, nullable=True)
    state: Mapped[str] = mapped_column(String(16), default="open")
    """open, claimed (being solved), done."""
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)


class AuditEvent(Base):
    """Who (key), what (method, route, ids, status), when: one row per authenticated request,
    whatever its outcome (a body refused with 400, 413 or 422 included)."""

    __tablename__ = "audit_log"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    tenant_id: Mapped[str] = mapped_column(ForeignKey("tenants.id"), index=True)
    key_id: Mapped[int] = mapped_column(Integer)
    action: Mapped[str] = mapped_column(String(8))
    """create, read, update or delete."""
    route: Mapped[str] = mapped_column(String(200))
    resource_ids: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    status: Mapped[int] = mapped_column(Integer)
    at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now, index=True)


class Erasure(Base):
    """The ledger of erasures: which clinic erased which pseudonym, when. It outlives the patient
    (no foreign key) and every retention, holds no clinical data, and is what a restore replays
    onto an older backup (service/erasure_ledger.py)."""

    __tablename__ = "erasures"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    tenant_id: Mapped[str] = mapped_column(String(64))
    patient_id: Mapped[str] = mapped_column(String(64))
    erased_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now, index=True)
    patient_created_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    """When the erased registration was made: a restore erases exactly that one, whatever the clocks
    of the hosts that registered and erased it (none for erasures older than migration 0011)."""
    __table_args__ = (UniqueConstraint("tenant_id", "patient_id", "erased_at", name="uq_erasures_entry"),)


class AuthFailure(Base):
    """A request refused for its credentials (an unknown or revoked key, a bad signed link): when,
    from where, on which route, why. Never the key or token itself."""

    __tablename__ = "auth_failures"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    client: Mapped[str] = mapped_column(String(64), index=True)
    """The client's address as the API process saw it."""
    method: Mapped[str] = mapped_column(String(8))
    path: Mapped[str] = mapped_column(String(200))
    reason: Mapped[str] = mapped_column(String(64))
    """missing key, invalid or revoked key, bad link, or rate limited."""
    tenant_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    """The tenant a bad signed link pointed into, when the job exists."""
    at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=now, index=True)
