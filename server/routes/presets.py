"""Named gain sets saved on the server: GET/POST /api/presets, DELETE /api/presets/{name}
(server/presets.py keeps them and says who may write what)."""
from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query
from pydantic import BaseModel, ConfigDict, Field

from server.deps import ServicesDep, Writer
from server.errors import responses
from server.routes.sessions import TOTAL, page_response
from sim.names import GainGroup

router = APIRouter(tags=["gains"])
GainValue = Annotated[Any, Field(description="a finite number, a list of them, a boolean or a name")]
PresetName = Annotated[str, Path(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9 _.\-]{0,63}$")]


class Preset(BaseModel):
    """A named gain set {group: {name: value}}; values are range-checked against the DP system's schema."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)
    name: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9 _.\-]{0,63}$",
                      description="1-64 characters: letters, digits, space, _ . - (starting with a letter or digit)")
    gains: dict[GainGroup, dict[str, GainValue]] = Field(min_length=1, description="{group: {name: value}}")


class PresetDeleted(BaseModel):
    ok: bool = True
    deleted: str


@router.get("/api/presets", responses={200: {"headers": TOTAL}, **responses(422)})
async def list_presets(svc: ServicesDep, offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
                       limit: Annotated[int, Query(ge=1, le=500)] = 100) -> list[Preset]:
    """The presets saved on the server, a page at a time (X-Total-Count: all of them). The DP system's
    own presets are not listed here: GET /api/sessions/{sid}/gains names them."""
    rows, total = svc.presets.page(offset, limit)
    return page_response(rows, {"X-Total-Count": total})


@router.post("/api/presets", status_code=201, responses=responses(401, 403, 409, 413, 422))
async def save_preset(body: Preset, svc: ServicesDep, who: Writer) -> Preset:
    """Save (or replace) a preset; the `preset` command applies it by name. Needs a control token (any
    running session's, or the instructor's); only the token that saved a preset, or the instructor's, may
    replace it. The DP system's preset names are read-only."""
    gains = {g: dict(v) for g, v in body.gains.items()}
    return await asyncio.to_thread(svc.presets.save, body.name, gains, svc.engine.gain_schema, who.owner,
                                   who.instructor)


@router.delete("/api/presets/{name}", responses=responses(401, 403, 404, 409))
async def delete_preset(name: PresetName, svc: ServicesDep, who: Writer) -> PresetDeleted:
    """Delete a preset: the token that saved it, or the instructor's."""
    await asyncio.to_thread(svc.presets.delete, name, who.owner, who.instructor)
    return PresetDeleted(deleted=name)
