"""API key administration, shared by ``wmplan keys`` and ``/v1/keys``: list, create, revoke.

Listings never hold a key: only its id, prefix, role, vehicle, name and dates.
"""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import select

from app.auth import create_key
from app.db import ApiKey, Database, utcnow


def key_doc(row: ApiKey) -> dict:
    """The listing form of a key row (JSON-ready)."""
    now = utcnow()
    state = "active"
    if row.revoked_at is not None:
        state = "revoked"
    elif row.expires_at is not None and row.expires_at <= now:
        state = "expired"
    iso = lambda t: t.isoformat() if t else None  # noqa: E731
    return {
        "id": row.id,
        "prefix": row.prefix,
        "role": row.role,
        "vehicle_id": row.vehicle_id,
        "name": row.name,
        "state": state,
        "created_at": iso(row.created_at),
        "expires_at": iso(row.expires_at),
        "revoked_at": iso(row.revoked_at),
    }


def list_keys(db: Database, include_inactive: bool = False) -> list[dict]:
    """Keys, newest first; revoked and expired ones only with ``include_inactive``."""
    with db.session() as s:
        rows = s.scalars(select(ApiKey).order_by(ApiKey.created_at.desc())).all()
    docs = [key_doc(r) for r in rows]
    return docs if include_inactive else [d for d in docs if d["state"] == "active"]


def new_key(
    db: Database, role: str, vehicle_id: str | None, name: str, expires_in_days: float | None
) -> dict:
    """Create a key; the document has the plaintext ``key`` (shown this once). Raises
    ValueError for a bad role / vehicle / expiry."""
    expires = None
    if expires_in_days is not None:
        if not 0 < expires_in_days <= 3650:
            raise ValueError("expires_in_days must be in (0, 3650]")
        expires = utcnow() + timedelta(days=expires_in_days)
    row, key = create_key(db, role, vehicle_id, name, expires)
    return {**key_doc(row), "key": key}


def revoke_key(db: Database, key_id: str, when: datetime | None = None) -> dict | None:
    """Revoke a key by id (refused from the next request on); None if there is no such key.
    Revoking twice keeps the first date."""
    with db.session() as s:
        row = s.get(ApiKey, key_id) if len(key_id) <= 32 else None
        if row is None:
            return None
        row.revoked_at = row.revoked_at or when or utcnow()
        s.flush()
        return key_doc(row)
