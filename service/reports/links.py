"""Shareable report links: an HMAC-signed, expiring token for one job (a browser sends no API key)."""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
import time

_PROCESS_SECRET = secrets.token_bytes(32)
_EXPIRES = re.compile(r"[0-9]{1,12}")
"""Unix seconds, ASCII digits only (``str.isdigit`` also takes '²', which ``int`` refuses)."""
_MAC = re.compile(r"[0-9a-f]{64}")
"""A SHA-256 HMAC in hex (``hmac.compare_digest`` raises on a non-ASCII string)."""


def _mac(secret: str | None, job_id: str, tenant: str, expires: int) -> str:
    key = secret.encode() if secret else _PROCESS_SECRET
    return hmac.new(key, f"report|{job_id}|{tenant}|{expires}".encode(), hashlib.sha256).hexdigest()


def sign(secret: str | None, job_id: str, tenant: str, ttl_s: int) -> tuple[str, int]:
    expires = int(time.time()) + ttl_s
    return f"{expires}.{_mac(secret, job_id, tenant, expires)}", expires


def verify(secret: str | None, token: str, job_id: str, tenant: str) -> bool:
    """True iff ``token`` was signed for this job and tenant and has not expired."""
    head, _, mac = token.partition(".")
    if not _EXPIRES.fullmatch(head) or not _MAC.fullmatch(mac) or int(head) < time.time():
        return False
    return hmac.compare_digest(mac, _mac(secret, job_id, tenant, int(head)))
