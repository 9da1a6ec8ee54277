"""Patients (pseudonym + model) and their interventions; everything scoped to the caller's tenant."""

from __future__ import annotations

import re
import uuid
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Response
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm.exc import StaleDataError

from solver.bilevel.worst_case import validate_analysis
from solver.calibration.misfit import stored_poor_fit_because
from solver.model.anthropometry import patient_from_exam
from solver.model.intervention import Intervention as SolverIntervention
from solver.model.parameters import to_units
from solver.model.patient import PatientModel

from ..auth import DB, Tenant
from ..erasure import erase_patient, forget_pages
from ..job_request import CalibratedTo
from ..job_types import JobType
from ..json_body import JsonTextRoute
from ..lifecycle import JobState
from ..models import Intervention, Job, Patient, PatientVersion
from ..params import PSEUDONYM, Limit, PatientId, Uuid
from ..schemas import (
    InterventionCreate,
    InterventionOut,
    NewVersion,
    PatientBody,
    PatientCreate,
    PatientOut,
    PatientSummary,
    PatientUpdate,
    PatientVersionOut,
)
from ..validation import patient_model, unprocessable

router = APIRouter(tags=["patients"], route_class=JsonTextRoute)


def _out(p: Patient) -> PatientOut:
    m = patient_model(p.model)
    return PatientOut(id=p.id, model=p.model, exam=p.exam, version=p.version or 1,
                      p_preop_deg=to_units(m.parameters, m.p()), parameters=list(m.parameters),
                      created_at=p.created_at, updated_at=p.updated_at)


def _model_of(body: PatientBody) -> tuple[dict, dict | None, str]:
    """(model JSON, exam JSON, source) of a create or update body."""
    if body.exam is not None:
        try:
            model = patient_from_exam(body.exam).to_dict()
        except ValueError as e:
            unprocessable(("exam",), e)
        patient_model(model)
        return model, body.exam.model_dump(mode="json"), "exam"
    assert body.model is not None
    data = body.model.model_dump()
    patient_model(data)
    return data, None, "model"


CALIBRATION_SOURCE = "calibration job {job} to gait {gait}"
_CALIBRATION = re.compile(r"^calibration job (\S+) to gait ")


def calibration_of(s: DB, tenant: str, p: Patient) -> CalibratedTo | None:
    """When the patient's current model came from a calibration: that job's measured gait (as it
    froze it) and the fit's RMS, for the reports of later jobs."""
    v = s.get(PatientVersion, (tenant, p.id, p.version))
    m = _CALIBRATION.match(v.source) if v is not None else None
    j = s.get(Job, m.group(1)) if m else None
    if j is None or j.tenant_id != tenant or not j.request.get("gait"):
        return None
    res = j.result or {}
    because = stored_poor_fit_because(res)
    return CalibratedTo(job_id=j.id, gait=j.request["gait"], rms_deg=res.get("rms_deg", {}),
                        poor_fit=bool(because), poor_fit_threshold_deg=res.get("poor_fit_threshold_deg"),
                        poor_fit_because=because, fitted=list(res.get("fit") or []))


def add_version(s: DB, p: Patient, model: dict, source: str) -> None:
    """The patient's next model version, made current (the old ones are kept)."""
    last = s.scalar(select(func.max(PatientVersion.version)).where(PatientVersion.tenant_id == p.tenant_id,
                                                                   PatientVersion.patient_id == p.id)) or 0
    p.model, p.version = model, last + 1
    s.add(PatientVersion(tenant_id=p.tenant_id, patient_id=p.id, version=last + 1, model=model, source=source[:200]))


def _physics(model: dict) -> dict:
    """A patient model without its default intervention parameters (a calibration job freezes the
    fitted ones there)."""
    return {k: v for k, v in model.items() if k != "parameters"}


def get_patient(s: DB, tenant: str, patient_id: str) -> Patient:
    p = s.get(Patient, (tenant, patient_id))
    if p is None:
        raise HTTPException(404, f"patient {patient_id!r} not found")
    return p


def commit_for_patient(s: DB, tenant: str, patient_id: str) -> None:
    """Commit what the request wrote for the patient, unless it was erased since ``get_patient``
    (a request that parses a recording or builds a model takes long enough): then 404 and nothing
    stored. The writes are flushed first, which takes SQLite's write lock (or updates the
    patient's row: an erased one matched none), then the patient's row is read ``FOR UPDATE``,
    which on Postgres waits for an erasure that holds it."""
    try:
        s.flush()
    except StaleDataError:
        s.rollback()
        raise HTTPException(404, f"patient {patient_id!r} not found") from None
    if s.scalar(select(Patient.id).where(Patient.tenant_id == tenant, Patient.id == patient_id)
                .with_for_update()) is None:
        s.rollback()
        raise HTTPException(404, f"patient {patient_id!r} not found")
    s.commit()


@router.post("/patients", status_code=201, response_model=PatientOut)
def create_patient(body: PatientCreate, tenant: Tenant, s: DB, response: Response) -> PatientOut:
    """From ``model`` or from ``exam`` (the model is then built from it and can be read back)."""
    data, exam, source = _model_of(body)
    if s.get(Patient, (tenant, body.id)) is not None:
        raise HTTPException(409, f"patient {body.id!r} exists; PUT /patients/{body.id} updates it")
    p = Patient(tenant_id=tenant, id=body.id, model=data, exam=exam, version=0)
    s.add(p)
    try:
        s.flush()
    except IntegrityError:  # registered by a request that came at the same moment
        s.rollback()
        raise HTTPException(409, f"patient {body.id!r} exists; PUT /patients/{body.id} updates it") from None
    add_version(s, p, data, source)
    s.commit()
    response.headers["Location"] = f"/patients/{p.id}"
    return _out(p)


@router.get("/patients", response_model=list[PatientSummary])
def list_patients(tenant: Tenant, s: DB, limit: Limit = 100,
                  after: Annotated[str | None, Query(pattern=PSEUDONYM, description="the last id of the previous page")]
                  = None) -> list[PatientSummary]:
    """The clinic's patients by id, a page at a time (``after`` the last id seen); the model is at
    ``href``."""
    q = select(Patient.id, Patient.created_at, Patient.updated_at).where(Patient.tenant_id == tenant)
    if after is not None:
        q = q.where(Patient.id > after)
    return [PatientSummary(id=r.id, created_at=r.created_at, updated_at=r.updated_at, href=f"/patients/{r.id}")
            for r in s.execute(q.order_by(Patient.id).limit(limit))]


@router.get("/patients/{patient_id}", response_model=PatientOut)
def read_patient(patient_id: PatientId, tenant: Tenant, s: DB) -> PatientOut:
    return _out(get_patient(s, tenant, patient_id))


@router.put("/patients/{patient_id}", response_model=PatientOut)
def update_patient(patient_id: PatientId, body: PatientUpdate, tenant: Tenant, s: DB) -> PatientOut:
    """A new version of the model (from ``model`` or ``exam``); the earlier ones are kept."""
    p = get_patient(s, tenant, patient_id)
    data, exam, source = _model_of(body)
    p.exam = exam  # a model given as such was not built from the exam stored before
    add_version(s, p, data, source)
    commit_for_patient(s, tenant, patient_id)
    return _out(p)


@router.get("/patients/{patient_id}/versions", response_model=list[PatientVersionOut])
def list_versions(patient_id: PatientId, tenant: Tenant, s: DB) -> list[PatientVersionOut]:
    """Every model the patient has had, oldest first; the last is the current one."""
    get_patient(s, tenant, patient_id)
    rows = s.scalars(select(PatientVersion).where(PatientVersion.tenant_id == tenant,
                                                  PatientVersion.patient_id == patient_id)
                     .order_by(PatientVersion.version))
    return [PatientVersionOut(version=v.version, source=v.source, created_at=v.created_at, model=v.model)
            for v in rows]


@router.post("/patients/{patient_id}/versions", status_code=201, response_model=PatientOut)
def save_calibration(patient_id: PatientId, body: NewVersion, tenant: Tenant, s: DB, response: Response
                     ) -> PatientOut:
    """Make a calibration's patient the new pre-operative model (a new version; the old kept)."""
    p = get_patient(s, tenant, patient_id)
    j = s.get(Job, body.calibration_job_id)
    if j is None or j.tenant_id != tenant or j.patient_id != patient_id:
        raise HTTPException(404, f"job {body.calibration_job_id!r} not found for patient {patient_id!r}")
    if j.type != JobType.calibrate:
        unprocessable(("calibration_job_id",), f"calibration_job_id: job {j.id} is a {j.type} job, not calibrate")
    calibrated = (j.result or {}).get("calibrated_patient")
    if j.state != JobState.succeeded or not calibrated:
        raise HTTPException(409, f"job {j.id} is {j.state}; no calibrated patient to save")
    because = stored_poor_fit_because(j.result or {})
    if because and not body.accept_poor_fit:
        raise HTTPException(409, f"job {j.id} fits the measured gait poorly ({'; '.join(because)}): "
                                 "its model may not be this child's; send accept_poor_fit: true to save it anyway "
                                 "(the reports of jobs submitted afterwards then say so)")
    source = CALIBRATION_SOURCE.format(job=j.id, gait=j.gait_id)
    current = s.get(PatientVersion, (tenant, patient_id, p.version))
    if current is not None and current.source == source:
        raise HTTPException(409, f"job {j.id}'s calibrated patient is already the current model (version {p.version})")
    if _physics(j.request.get("model") or {}) != _physics(p.model):
        raise HTTPException(409, f"the patient's model has changed since job {j.id} was submitted (it is now "
                                 f"version {p.version}): saving this calibration would undo that change; "
                                 "calibrate the current model again")
    patient_model(calibrated)
    add_version(s, p, calibrated, source)
    commit_for_patient(s, tenant, patient_id)
    response.headers["Location"] = f"/patients/{patient_id}"
    return _out(p)


@router.delete("/patients/{patient_id}", status_code=204)
def delete_patient(patient_id: PatientId, tenant: Tenant, s: DB) -> Response:
    """Erase the patient (GDPR Art. 17): the model, its interventions, its jobs with their results,
    parts and links, and every solution solved for it (the clinic's warm starts included). Its
    report links then find nothing. 409 while one of its jobs is queued or running."""
    get_patient(s, tenant, patient_id)
    erase_patient(s, tenant, patient_id)
    return Response(status_code=204)


# -- interventions ------------------------------------------------------------------------------


def _iout(i: Intervention) -> InterventionOut:
    spec = SolverIntervention.from_spec(i.spec).to_spec()
    return InterventionOut(id=i.id, patient_id=i.patient_id, created_at=i.created_at, **spec)


def check_intervention(model_data: dict, body: dict) -> dict:
    """The solver's checks of the parameters, Ω_p, p_nom and the assessment, as 422s naming the
    field; the stored form of the intervention."""
    deg = body.get("p_nominal") is None and body.get("box") is None
    names = {"nominal": "p_nominal_deg" if deg else "p_nominal", "box": "box_deg" if deg else "box"}
    try:
        iv = SolverIntervention.from_spec(body, model_data.get("parameters", []))
    except ValueError as e:
        field = str(e).split(":", 1)[0].split("[", 1)[0]
        unprocessable(({"p_nominal": "p_nominal", "box": "box", "p_nominal_deg": "p_nominal_deg",
                        "box_deg": "box_deg"}.get(field, "parameters"),), e)
    try:
        m = PatientModel.from_dict({**model_data, "parameters": list(iv.parameters)})
    except ValueError as e:  # the intervention's parameters, which the body gives (a duplicate, say)
        unprocessable(("parameters",), e)
    try:
        box = iv.box_internal()
    except ValueError as e:
        unprocessable((names["box"],), f"{names['box']}: {e}")
    try:
        validate_analysis(m, box, "worst_case", iv.nominal_internal(), iv.assessment, names["box"], names["nominal"])
    except ValueError as e:
        field = str(e).split(":", 1)[0].split(".")[0]
        unprocessable((field,) if field in (*names.values(), "assessment") else ("parameters",), e)
    return iv.to_spec()


@router.post("/patients/{patient_id}/interventions", status_code=201, response_model=InterventionOut,
             tags=["interventions"])
def create_intervention(patient_id: PatientId, body: InterventionCreate, tenant: Tenant, s: DB,
                        response: Response) -> InterventionOut:
    p = get_patient(s, tenant, patient_id)
    spec = check_intervention(p.model, body.model_dump())
    i = Intervention(id=str(uuid.uuid4()), tenant_id=tenant, patient_id=patient_id, spec=spec)
    s.add(i)
    commit_for_patient(s, tenant, patient_id)
    response.headers["Location"] = f"/patients/{patient_id}/interventions/{i.id}"
    return _iout(i)


@router.get("/patients/{patient_id}/interventions", response_model=list[InterventionOut], tags=["interventions"])
def list_interventions(patient_id: PatientId, tenant: Tenant, s: DB) -> list[InterventionOut]:
    get_patient(s, tenant, patient_id)
    rows = s.scalars(select(Intervention).where(Intervention.tenant_id == tenant,
                                                Intervention.patient_id == patient_id)
                     .order_by(Intervention.created_at))
    return [_iout(i) for i in rows]


def get_intervention(s: DB, tenant: str, patient_id: str, intervention_id: str) -> Intervention:
    i = s.get(Intervention, intervention_id)
    if i is None or i.tenant_id != tenant or i.patient_id != patient_id:
        raise HTTPException(404, f"intervention {intervention_id!r} not found")
    return i


@router.get("/patients/{patient_id}/interventions/{intervention_id}", response_model=InterventionOut,
            tags=["interventions"])
def read_intervention(patient_id: PatientId, intervention_id: Uuid, tenant: Tenant, s: DB) -> InterventionOut:
    return _iout(get_intervention(s, tenant, patient_id, intervention_id))


@router.delete("/patients/{patient_id}/interventions/{intervention_id}", status_code=204, tags=["interventions"])
def delete_intervention(patient_id: PatientId, intervention_id: Uuid, tenant: Tenant, s: DB) -> Response:
    s.delete(get_intervention(s, tenant, patient_id, intervention_id))
    s.commit()
    forget_pages(s, f"deletion of intervention {intervention_id}")
    return Response(status_code=204)
