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
    progress_interval_s: float = 0.5
    """Progress is written to the job row at most this often (the last event always)."""

    report_link_secret: str | None = None
    """HMAC key of shareable report links; unset, each API process draws a random one (links then
    stop working when it restarts; set it when several API processes serve one database)."""
    report_link_ttl_s: int = 3600

    def db_url(self) -> str:
        return self.database_url or f"sqlite:///{(self.data_dir / 'gaitplan.db').resolve()}"


@lru_cache
def get_settings() -> Settings:
    return Settings()
