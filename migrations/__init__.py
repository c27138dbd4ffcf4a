"""Alembic migrations of the wmplan database (our tables and the Procrastinate queue schema)."""
