"""Settings from the environment (pydantic-settings): the same code embedded or distributed."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """``GAITPLAN_*`` variables; ``DATABASE_URL`` and ``REDIS_URL`` as the field names say."""

    model_config = SettingsConfigDict(env_prefix="GAITPLAN_", populate_by_name=True)

    data_dir: Path = Path.home() / ".local" / "share" / "gaitplan"
    database_url: str | None = Field(default=None, validation_alias="DATABASE_URL")
    redis_url: str | None = Field(default=None, validation_alias="REDIS_URL")
    max_job_s: int = 3600
    """Longest allowed job; the broker's visibility timeout is set above it."""
    api_threads: int = Field(default=4, ge=1, le=64)
    """Threads that run the blocking route handlers. Few threads serve requests in turn instead of
    interleaving dozens of them under the GIL, which is what made the latency tail (benchmarks/)."""
    solver_threads: int = Field(default=2, ge=1, le=64)
    """Threads per solve (OCPOptions.threads). 2 makes one analysis fastest on a 2-core machine;
    with as many worker processes as cores, 1 lets parts of a fanned-out job run side by side
    instead of sharing the cores (benchmarks/sweep_fanout.py --threads)."""
    progress_interval_s: float = 0.5
    """Progress is written to the job row at most this often (the last event always)."""

    reaper_interval_s: float = 10.0
    """How often the API looks for stale leases (0: never); see service/reaper.py."""
    lease_s: float = Field(default=60.0, gt=0)
    """A running job's or part's worker renews its lease every lease_s / 4; one not renewed for
    lease_s is queued again. Workers and API must agree on it (serve passes one environment)."""
    cancel_grace_s: float = Field(default=30.0, gt=0)
    """A running job cancelled this long ago that has not stopped at a step (one long IPOPT solve) ends
    its worker process, which the pool replaces (worker/cancel_watch.py)."""
    queued_resend_s: float = Field(default=300.0, gt=0)
    """A job or part queued this long has its message sent again (a broker that restarted without
    persistence forgot it; a duplicate is harmless)."""
    report_link_secret: str | None = None
    """HMAC key of shareable report links; unset, each API process draws a random one (links then
    stop working when it restarts; set it when several API processes serve one database)."""
    report_link_ttl_s: int = 3600
    trusted_proxies: str = ""
    """Addresses of the reverse proxies whose X-Forwarded-For names the client (comma-separated,
    as uvicorn's ``forwarded_allow_ips``); empty: none, so no client can forge the address that
    the failed-authentication lockout counts."""
    max_auth_failures: int = Field(default=20, ge=1)
    """Failed authentications from one client within auth_failure_window_s before it gets 429s
    (counted per API process)."""
    auth_failure_window_s: float = Field(default=60.0, gt=0)
    auth_failure_retention_days: float = Field(default=90.0, gt=0)
    """Refused requests (client address, path) are deleted after this (service/retention.py)."""
    audit_retention_days: float | None = Field(default=None, gt=0)
    """Audit rows are deleted after this; unset: kept for ever (the hospital's rules decide)."""
    max_body_bytes: int = 1_000_000
    max_upload_bytes: int = 50_000_000
    """A measured gait's file (POST /patients/{id}/gaits)."""
    """Larger request bodies are refused with 413 (a patient model is about 3 kB)."""
    cors_origins: list[str] = []
    """Origins a browser app may call the API from; none by default (CORS closed)."""
    max_active_jobs: int = 20
    """Per tenant, queued + running; beyond it POST /jobs is a 429. A tenant row's ``limits`` overrides
    this and the two below by name."""
    max_sweep_points: int = 441
    max_starts: int = 16

    def limits(self, overrides: dict[str, int] | None = None) -> dict[str, int]:
        base = {"max_active_jobs": self.max_active_jobs, "max_sweep_points": self.max_sweep_points,
                "max_starts": self.max_starts}
        return base | {k: int(v) for k, v in (overrides or {}).items() if k in base}

    def db_url(self) -> str:
        return self.database_url or f"sqlite:///{(self.data_dir / 'gaitplan.db').resolve()}"


@lru_cache
def get_settings() -> Settings:
    return Settings()
