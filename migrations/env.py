"""Alembic environment: the URL comes from the caller's config (service.storage.migrate) or
from DATABASE_URL; the metadata from service.models."""

from __future__ import annotations

import os

from alembic import context
from sqlalchemy import engine_from_config, pool

from service.models import Base

config = context.config
url = config.get_main_option("sqlalchemy.url") or os.environ.get("DATABASE_URL") or "sqlite:///gaitplan.db"
target_metadata = Base.metadata


def run_offline() -> None:
    context.configure(url=url, target_metadata=target_metadata, literal_binds=True, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    connectable = engine_from_config({"sqlalchemy.url": url}, prefix="sqlalchemy.", poolclass=pool.NullPool)
    with connectable.connect() as connection:
        if connection.dialect.name == "sqlite":
            # As every connection of the service's (storage.engine_for): what a migration rewrites
            # or drops (0013's file names) is overwritten in the file, not left in free pages.
            connection.exec_driver_sql("PRAGMA secure_delete = ON")
            connection.commit()  # the pragma began a transaction; the migrations' own must be theirs
        context.configure(connection=connection, target_metadata=target_metadata, render_as_batch=True)
        with context.begin_transaction():
            context.run_migrations()
        if connection.dialect.name == "sqlite":  # the old pages' images leave the WAL too
            connection.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
            connection.commit()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
