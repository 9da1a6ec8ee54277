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


def _mac(secret: str | None, job_id: str, tenant: str, key_id: int, expires: int) -> str:
    key = secret.encode() if secret else _PROCESS_SECRET
    return hmac.new(key, f"report|{job_id}|{tenant}|{key_id}|{expires}".encode(), hashlib.sha256).hexdigest()


def sign(secret: str | None, job_id: str, tenant: str, key_id: int, ttl_s: int) -> tuple[str, int]:
    """``expires.key_id.mac``: the link names the key that made it, so that revoking the key voids it."""
    expires = int(time.time()) + ttl_s
    return f"{expires}.{key_id}.{_mac(secret, job_id, tenant, key_id, expires)}", expires


def verify(secret: str | None, token: str, job_id: str, tenant: str) -> int | None:
    """The id of the key that signed ``token`` for this job and tenant, if it has not expired; else None
    (the caller checks that key is still live)."""
    head, _, rest = token.partition(".")
    key, _, mac = rest.partition(".")
    if not (_EXPIRES.fullmatch(head) and _EXPIRES.fullmatch(key) and _MAC.fullmatch(mac)) or int(head) < time.time():
        return None
    return int(key) if hmac.compare_digest(mac, _mac(secret, job_id, tenant, int(key), int(head))) else None
