"""The report page of a job (HTML), a shareable link to it, and the job as one ZIP."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request, Response
from fastapi.responses import HTMLResponse
from fastapi.security import HTTPAuthorizationCredentials
from sqlalchemy import select

from ..auth import DB, bearer, principal
from ..authenticate import client_of
from ..json_body import JsonTextRoute
from ..models import ApiKey, Job
from ..params import Token, Uuid
from ..reports.bundle import job_zip
from ..reports.links import sign, verify
from ..reports.load import job_solution_rows, report_input
from ..reports.page import render_report
from ..schemas import ReportLinkOut

router = APIRouter(tags=["reports"], route_class=JsonTextRoute)


def job_for_viewer(job_id: str, request: Request, s: DB, token: str | None,
                   creds: HTTPAuthorizationCredentials | None) -> Job:
    """The job, for its tenant's API key or for a valid signed link. A bad link is a 404 whether
    the job exists or not (no oracle), and counts as a failed authentication."""
    j = s.get(Job, job_id)
    if getattr(request.state, "principal", None) is None and token is not None:
        secret = request.app.state.settings.report_link_secret
        signer = verify(secret, token, job_id, j.tenant_id) if j is not None else None
        live = signer is not None and j is not None and s.scalar(select(ApiKey.id).where(
            ApiKey.id == signer, ApiKey.tenant_id == j.tenant_id, ApiKey.revoked.is_(False))) is not None
        if j is None or not live:
            request.app.state.auth_attempts.record(client_of(request.scope), request.method, request.url.path,
                                                   "bad or expired link", j.tenant_id if j else None)
            raise HTTPException(404, "job not found (or the link expired)")
        request.state.audit = (j.tenant_id, 0)  # key 0 in the audit log: a signed link
        return j
    who = principal(request, creds).tenant
    if j is None or j.tenant_id != who:
        raise HTTPException(404, f"job {job_id!r} not found")
    return j


Creds = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]


@router.get("/jobs/{job_id}/report", response_class=HTMLResponse)
def report(job_id: Uuid, request: Request, creds: Creds, s: DB,
           token: Token = None) -> HTMLResponse:
    """The clinician's page: verdict, outcome table, plots, animation; refreshes itself while running."""
    j = job_for_viewer(job_id, request, s, token, creds)
    return HTMLResponse(render_report(report_input(s, j), link_token=token))


@router.post("/jobs/{job_id}/report-link")
def report_link(job_id: Uuid, request: Request, creds: Creds, s: DB) -> ReportLinkOut:
    """A link to the report (and the ZIP) that works in a browser without the API key, until it
    expires or the key that made it is revoked."""
    who = principal(request, creds)
    j = s.get(Job, job_id)
    if j is None or j.tenant_id != who.tenant:
        raise HTTPException(404, f"job {job_id!r} not found")
    st = request.app.state.settings
    token, expires = sign(st.report_link_secret, job_id, who.tenant, who.key_id, st.report_link_ttl_s)
    return ReportLinkOut(url=f"/jobs/{job_id}/report?token={token}",
                         expires_at=dt.datetime.fromtimestamp(expires, dt.UTC).isoformat())


@router.get("/jobs/{job_id}/export.zip")
def export_zip(job_id: Uuid, request: Request, creds: Creds, s: DB,
               token: Token = None) -> Response:
    """report.html, result.json, request.json, both phases' .bioMod, and every solution as JSON, CSV, .mot."""
    j = job_for_viewer(job_id, request, s, token, creds)
    if j.state != "succeeded":
        raise HTTPException(409, f"job {job_id} is {j.state}; no export" + (f": {j.error}" if j.error else ""))
    r = report_input(s, j)
    data = job_zip(r, render_report(r), [(role, sol.id, sol.data) for role, sol in job_solution_rows(s, job_id)])
    return Response(data, media_type="application/zip",
                    headers={"Content-Disposition": f'attachment; filename="gaitplan-{j.type}-{job_id}.zip"'})
