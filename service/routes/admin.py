"""A tenant's admin key: its audit log, its API keys (list, create, revoke) and its limits."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query, Request
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select

from ..auth import DB, Admin, Tenant
from ..json_body import JsonTextRoute
from ..middleware import flush_audit
from ..models import ApiKey, AuditEvent
from ..models import Tenant as TenantRow
from ..params import Limit
from ..schemas import AuditEventOut, KeyOut, NewKeyOut, RevokedKeyOut
from ..storage import create_key
from ..validation import unprocessable_at

router = APIRouter(tags=["admin"], route_class=JsonTextRoute)


class KeyCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    admin: bool = Field(default=False, description="may read the audit log and manage keys (true or false)")


@router.get("/audit")
def audit_log(key: Admin, s: DB, request: Request, limit: Limit = 100,
              since: Annotated[dt.datetime | None, Query(description="only events at or after this time")] = None
              ) -> list[AuditEventOut]:
    """Who (key id; 0 is a signed report link) did what (action, route, ids, status) and when,
    newest first: every authenticated request of this tenant."""
    flush_audit(request.app.state.settings.db_url())
    q = select(AuditEvent).where(AuditEvent.tenant_id == key.tenant)
    if since is not None:
        # SQLite compares the stored text: an offset given must become UTC first (naive = UTC)
        try:
            q = q.where(AuditEvent.at >= (since.astimezone(dt.UTC) if since.tzinfo else since.replace(tzinfo=dt.UTC)))
        except OverflowError:
            unprocessable_at(("query", "since"), "since: in UTC this time lies outside years 1 to 9999", str(since))
    return [AuditEventOut(id=e.id, key_id=e.key_id, action=e.action, route=e.route, resource_ids=e.resource_ids,
                          status=e.status, at=e.at)
            for e in s.scalars(q.order_by(AuditEvent.id.desc()).limit(limit))]


@router.get("/keys")
def list_keys(key: Admin, s: DB) -> list[KeyOut]:
    """This tenant's keys: id, first characters, admin, revoked, created (never the key itself)."""
    return [KeyOut(id=k.id, prefix=k.prefix, admin=k.admin, revoked=k.revoked, created_at=k.created_at)
            for k in s.scalars(select(ApiKey).where(ApiKey.tenant_id == key.tenant).order_by(ApiKey.id))]


@router.post("/keys", status_code=201)
def new_key(body: KeyCreate, key: Admin, request: Request) -> NewKeyOut:
    """A new key of this tenant; shown once, stored only as its hash."""
    return NewKeyOut(key=create_key(request.app.state.settings.db_url(), key.tenant, admin=body.admin))


@router.delete("/keys/{key_id}")
def revoke_key(key_id: Annotated[int, Path(ge=1, le=2**31 - 1)], key: Admin, s: DB) -> RevokedKeyOut:
    """Revoke a key of this tenant: refused from the next request on."""
    k = s.get(ApiKey, key_id)
    if k is None or k.tenant_id != key.tenant:
        raise HTTPException(404, f"key {key_id} not found")
    k.revoked = True
    s.commit()
    return RevokedKeyOut(id=k.id, revoked=True)


@router.get("/limits")
def limits(tenant: Tenant, s: DB, request: Request) -> dict[str, int]:
    """The limits that apply to this tenant (service defaults with its overrides), for any of its
    keys: a clinician whose job was refused 429 may read why."""
    row = s.get(TenantRow, tenant)
    return request.app.state.settings.limits(row.limits if row else None)
