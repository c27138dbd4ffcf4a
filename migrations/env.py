"""Alembic environment: the URL is the config's ``sqlalchemy.url`` (set by
``app.migrate.upgrade``) or ``WMPLAN_DATABASE_URL``."""

from __future__ import annotations

import os

from alembic import context
from sqlalchemy import create_engine

from app.db import Base, sqlalchemy_url

config = context.config
target_metadata = Base.metadata


def _url() -> str:
    url = config.get_main_option("sqlalchemy.url") or os.environ.get("WMPLAN_DATABASE_URL")
    if not url:
        raise SystemExit("set WMPLAN_DATABASE_URL (or run `wmplan serve`, which migrates itself)")
    return sqlalchemy_url(url)


def run_migrations_online() -> None:
    engine = create_engine(_url())
    with engine.connect() as conn:
        context.configure(connection=conn, target_metadata=target_metadata)
        with context.begin_transaction():
            context.run_migrations()
    engine.dispose()


if context.is_offline_mode():
    context.configure(url=_url(), target_metadata=target_metadata, literal_binds=True)
    with context.begin_transaction():
        context.run_migrations()
else:
    run_migrations_online()
