"""Alembic builds the schema the SQLAlchemy models describe, from an empty database, and back."""

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect

from app.db import Base, sqlalchemy_url
from app.migrate import downgrade, upgrade


def test_upgrade_head_matches_the_models_and_downgrades(db_url: str) -> None:
    upgrade(db_url)
    eng = create_engine(sqlalchemy_url(db_url))
    try:
        with eng.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            diffs = compare_metadata(ctx, Base.metadata)
            tables = set(inspect(conn).get_table_names())
        # Procrastinate's tables are the migration's, not our models': ignore those diffs.
        ours = [d for d in diffs if "procrastinate" not in str(d)]
        assert ours == [], ours
        want = {"plans", "telemetry", "api_keys", "idempotency_keys", "procrastinate_jobs"}
        assert want <= tables
        downgrade(db_url, "base")
        with eng.connect() as conn:
            assert set(inspect(conn).get_table_names()) <= {"alembic_version"}
    finally:
        eng.dispose()
