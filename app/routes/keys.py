"""``/v1/keys``: operators list, create and revoke API keys."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field

from app.auth import AS_OPERATOR, AS_READER, Principal
from app.keys_admin import list_keys, new_key, revoke_key
from app.problems import ERRORS, Problem
from app.schemas import VEHICLE_ID, RequestBody
from services.domain import Label

router = APIRouter(prefix="/v1", responses=ERRORS, tags=["keys"])


class KeyRequest(RequestBody):
    role: Literal["operator", "vessel", "viewer"]
    vehicle_id: str | None = Field(None, pattern=VEHICLE_ID, description="vessel keys only")
    name: Label = ""
    expires_in_days: float | None = Field(None, gt=0, le=3650, description="unset: never")


class KeyOut(BaseModel):
    id: str
    prefix: str
    role: str
    vehicle_id: str | None
    name: str
    state: Literal["active", "revoked", "expired"]
    created_at: str
    expires_at: str | None
    revoked_at: str | None
    key: str | None = Field(None, description="the key itself: in the create answer only")


@router.get("/keys", response_model=list[KeyOut])
def get_keys(
    request: Request,
    _: Principal = AS_OPERATOR,
    include_inactive: bool = Query(
        False, alias="all", description="include revoked and expired keys"
    ),
):
    """The service's API keys (never the keys themselves), newest first."""
    return list_keys(request.app.state.rt.db, include_inactive=include_inactive)


@router.post("/keys", status_code=201, response_model=KeyOut)
def post_key(request: Request, req: KeyRequest, _: Principal = AS_OPERATOR):
    """Create a key; the answer carries it, the only time it is shown."""
    try:
        doc = new_key(
            request.app.state.rt.db, req.role, req.vehicle_id, req.name, req.expires_in_days
        )
    except ValueError as exc:
        raise Problem(422, "Invalid request", str(exc)) from None
    return JSONResponse(doc, status_code=201)


@router.post("/keys/{key_id}/revoke", response_model=KeyOut)
def post_revoke(request: Request, key_id: str, who: Principal = AS_OPERATOR):
    """Revoke a key: every request with it is refused from now on. An operator cannot revoke
    the key it is using (so a service is never left without one by accident)."""
    if key_id == who.id:
        raise Problem(409, "Conflict", "this is the key of this request; revoke it with another")
    doc = revoke_key(request.app.state.rt.db, key_id)
    if doc is None:
        raise Problem(404, "Not Found", f"no key {key_id!r}")
    return doc


class MeOut(BaseModel):
    key_id: str
    role: Literal["operator", "vessel", "viewer"]
    vehicle_id: str | None = Field(None, description="vessel keys: the vehicle it may replan")


@router.get("/me", response_model=MeOut)
def me(who: Principal = AS_READER) -> MeOut:
    """The key this request was signed with: its role (what a client may offer its user)."""
    return MeOut(key_id=who.id, role=who.role, vehicle_id=who.vehicle_id)
