"""Measured gaits of a patient: upload a C3D, .mot/.sto or CSV; read what was found; delete."""

from __future__ import annotations

import hashlib
import uuid
from typing import Annotated, Any

from fastapi import APIRouter, Depends, File, HTTPException, Request, Response, UploadFile
from sqlalchemy import select
from sqlalchemy.orm import defer

from solver.measured.c3d_file import C3DReaderBusy
from solver.measured.gait import MeasuredGait
from solver.measured.read import FORMATS, read_gait
from solver.summaries import GaitCyclesSummary

from ..auth import DB, Tenant
from ..erasure import forget_pages
from ..json_body import JsonTextRoute
from ..models import Job, MeasuredGaitRow
from ..params import PatientId, Uuid
from ..schemas import GaitOut
from ..validation import unprocessable, unprocessable_at
from .patients import commit_for_patient, get_patient

router = APIRouter(tags=["measured gaits"], route_class=JsonTextRoute)


def _out(g: MeasuredGaitRow) -> GaitOut:
    base = f"/patients/{g.patient_id}/gaits/{g.id}"
    return GaitOut(id=g.id, patient_id=g.patient_id, format=g.format, sha256=g.sha256,
                   summary=g.summary, created_at=g.created_at, links={"self": base, "cycles": f"{base}/cycles"})


def upload_name(sha256: str) -> str:
    """What a stored gait's ``source`` calls its file: 'upload 3f2a9c1b7d4e', its SHA-256's start."""
    return f"upload {sha256[:12]}"


def get_gait(s: DB, tenant: str, patient_id: str, gait_id: str) -> MeasuredGaitRow:
    g = s.get(MeasuredGaitRow, gait_id)
    if g is None or g.tenant_id != tenant or g.patient_id != patient_id:
        raise HTTPException(404, f"measured gait {gait_id!r} not found")
    return g


async def one_recording(request: Request) -> None:
    """One ``file`` part per upload: of several, FastAPI would keep the last without a word."""
    n = len((await request.form()).getlist("file"))
    if n > 1:
        unprocessable_at(("body", "file"), f"file: one recording per upload, not {n}")


@router.post("/patients/{patient_id}/gaits", status_code=201, response_model=GaitOut,
             dependencies=[Depends(one_recording)])
def upload_gait(patient_id: PatientId, tenant: Tenant, s: DB, response: Response,
                file: Annotated[UploadFile, File(description="the recording: " + ", ".join(
                    f"{k} ({v})" for k, v in FORMATS.items()))]) -> GaitOut:
    """The sagittal angles and gait events are read and kept; the file itself is not, nor its name
    (a C3D's subject fields and a lab's file names may name the child): the gait is its upload's
    SHA-256. 422 saying what is missing: angles, events, the unit."""
    get_patient(s, tenant, patient_id)
    data = file.file.read()
    sha256 = hashlib.sha256(data).hexdigest()
    try:
        gait = read_gait(data, file.filename or "", name=upload_name(sha256))
    except ValueError as e:
        unprocessable(("file",) if not str(e).startswith("filename") else ("filename",), e)
    except C3DReaderBusy as e:
        raise HTTPException(503, str(e), {"Retry-After": "5"}) from None
    g = MeasuredGaitRow(id=str(uuid.uuid4()), tenant_id=tenant, patient_id=patient_id,
                        format=(file.filename or "").rsplit(".", 1)[-1].lower()[:8],
                        sha256=sha256, data=gait.to_dict(), summary=gait.summary())
    s.add(g)
    commit_for_patient(s, tenant, patient_id)
    response.headers["Location"] = f"/patients/{patient_id}/gaits/{g.id}"
    return _out(g)


def latest_gait(s: DB, tenant: str, patient_id: str) -> tuple[str, dict[str, Any]] | None:
    """The patient's most recently uploaded measured gait: (its id, its JSON form), or None."""
    g = s.scalars(select(MeasuredGaitRow).where(MeasuredGaitRow.tenant_id == tenant,
                                                MeasuredGaitRow.patient_id == patient_id)
                  .order_by(MeasuredGaitRow.created_at.desc(), MeasuredGaitRow.id.desc()).limit(1)).first()
    return (g.id, dict(g.data)) if g is not None else None


@router.get("/patients/{patient_id}/gaits", response_model=list[GaitOut])
def list_gaits(patient_id: PatientId, tenant: Tenant, s: DB) -> list[GaitOut]:
    get_patient(s, tenant, patient_id)
    rows = s.scalars(select(MeasuredGaitRow).options(defer(MeasuredGaitRow.data))
                     .where(MeasuredGaitRow.tenant_id == tenant,
                                                   MeasuredGaitRow.patient_id == patient_id)
                     .order_by(MeasuredGaitRow.created_at))
    return [_out(g) for g in rows]


@router.get("/patients/{patient_id}/gaits/{gait_id}", response_model=GaitOut)
def read_measured_gait(patient_id: PatientId, gait_id: Uuid, tenant: Tenant, s: DB) -> GaitOut:
    return _out(get_gait(s, tenant, patient_id, gait_id))


@router.get("/patients/{patient_id}/gaits/{gait_id}/cycles")
def gait_cycles(patient_id: PatientId, gait_id: Uuid, tenant: Tenant, s: DB) -> GaitCyclesSummary:
    """Each side's mean curves on its own cycle (0–100 % in 51 points, degrees, clinical signs);
    409 for a gait stored before a check it does not pass."""
    try:
        return MeasuredGait.from_dict(get_gait(s, tenant, patient_id, gait_id).data).cycles().summary()
    except ValueError as e:
        raise HTTPException(409, f"this gait, stored before gaitplan checked it so, does not pass: {e}; "
                                 "delete it and upload the corrected file") from None


@router.delete("/patients/{patient_id}/gaits/{gait_id}", status_code=204)
def delete_gait(patient_id: PatientId, gait_id: Uuid, tenant: Tenant, s: DB) -> Response:
    s.delete(get_gait(s, tenant, patient_id, gait_id))
    # Jobs that only drew it beside the model forget it too; a calibration keeps the gait it fitted
    # (its result is a fit to those data), as the patient's erasure removes both.
    for job in s.scalars(select(Job).where(Job.tenant_id == tenant, Job.patient_id == patient_id)):
        if (job.request or {}).get("shown_gait_id") == gait_id:
            job.request = {k: v for k, v in job.request.items() if k not in ("shown_gait", "shown_gait_id")}
    s.commit()
    forget_pages(s, f"deletion of measured gait {gait_id}")
    return Response(status_code=204)
