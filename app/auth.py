"""API keys and roles.

Keys are random 256-bit tokens (``wmp_...``), shown once at creation and stored as SHA-256
digests (a slow password hash buys nothing for keys of this entropy). Roles: ``operator``
(missions, maps, cancel, read), ``vessel`` (telemetry / replan and read, for its own vehicle id
only), ``viewer`` (read). Sent as ``Authorization: Bearer <key>`` or ``X-API-Key: <key>``.
"""

from __future__ import annotations

import hashlib
import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime

from fastapi import Request, Security
from fastapi.security import APIKeyHeader, HTTPBearer
from sqlalchemy import select

from app.db import ApiKey, Database, utcnow
from app.problems import Problem

ROLES = ("operator", "vessel", "viewer")
AUTH_CHALLENGE = 'Bearer realm="wmplan"'  # the WWW-Authenticate header of every 401


@dataclass(frozen=True)
class Principal:
    id: str
    role: str
    vehicle_id: str | None

    def may_see_vehicle(self, vehicle_id: str) -> bool:
        return self.role != "vessel" or self.vehicle_id == vehicle_id


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def create_key(
    db: Database,
    role: str,
    vehicle_id: str | None = None,
    name: str = "",
    expires_at: datetime | None = None,
) -> tuple[ApiKey, str]:
    """Store a new key; returns the row and the plaintext key (the only time it exists).
    ``expires_at`` (aware datetime): the key is refused from then on; None: never expires."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}; roles: {', '.join(ROLES)}")
    if role == "vessel" and not vehicle_id:
        raise ValueError("a vessel key needs --vehicle (the vehicle id it may replan)")
    if role != "vessel" and vehicle_id:
        raise ValueError("only vessel keys are bound to a vehicle")
    key = "wmp_" + secrets.token_urlsafe(32)
    if expires_at is not None and expires_at <= utcnow():
        raise ValueError("the expiry must be in the future")
    row = ApiKey(
        name=name,
        role=role,
        vehicle_id=vehicle_id,
        key_hash=hash_key(key),
        prefix=key[:10],
        expires_at=expires_at,
    )
    with db.session() as s:
        s.add(row)
    return row, key


def count_keys(db: Database) -> int:
    with db.session() as s:
        return len(s.scalars(select(ApiKey.id).where(ApiKey.revoked_at.is_(None))).all())


def presented_key(headers: Mapping[str, str]) -> str | None:
    """The key of ``Authorization: Bearer <key>`` or ``X-API-Key: <key>``, if any."""
    auth = headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip() or None
    return headers.get("x-api-key") or None


def lookup_principal(db: Database, key: str) -> tuple[Principal | None, str]:
    """The key's principal, or None and why it is refused (unknown, revoked, expired)."""
    if len(key) > 200:
        return None, "unknown API key"
    with db.session() as s:
        row = s.scalar(select(ApiKey).where(ApiKey.key_hash == hash_key(key)))
        if row is None:
            return None, "unknown API key"
        if row.revoked_at is not None:
            return None, "this API key was revoked"
        if row.expires_at is not None and row.expires_at <= utcnow():
            return None, "this API key expired"
        return Principal(row.id, row.role, row.vehicle_id), ""


def authenticate(request: Request) -> Principal:
    """FastAPI dependency: the caller (authenticated by :mod:`app.request_guard` before the
    body was read), or 401 where no guard ran."""
    p = request.scope.get("state", {}).get("principal")
    if p is not None:
        return p
    key = presented_key(request.headers)
    reason = "send an API key: Authorization: Bearer <key>"
    if key is not None:
        p, reason = lookup_principal(request.app.state.rt.db, key)
    if p is None:
        raise Problem(401, "Unauthorized", reason, headers={"WWW-Authenticate": AUTH_CHALLENGE})
    return p


# Declared for OpenAPI (securitySchemes, so /docs can authorize); the guard does the checking.
BEARER = HTTPBearer(auto_error=False, description="Authorization: Bearer <key>")
API_KEY_HEADER = APIKeyHeader(name="X-API-Key", auto_error=False, description="the same key")


def require(*roles: str):
    """Dependency factory: the caller, if its role is one of ``roles``; else 403."""

    def dep(
        request: Request, _b: object = Security(BEARER), _k: object = Security(API_KEY_HEADER)
    ) -> Principal:
        p = authenticate(request)
        if p.role not in roles:
            raise Problem(
                403, "Forbidden", f"role {p.role!r} may not do this; needs {' or '.join(roles)}"
            )
        return p

    return dep


# Route dependencies (module-level so FastAPI signatures stay short).
def _dep(*roles: str):
    from fastapi import Depends

    return Depends(require(*roles))


AS_OPERATOR = _dep("operator")
AS_VESSEL = _dep("vessel")
AS_READER = _dep("operator", "viewer", "vessel")
