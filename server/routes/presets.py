"""Named gain sets saved on the server: GET/POST /api/presets (server/presets.py keeps them)."""
from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field

from server.deps import Services, ServicesDep
from server.errors import CommandError
from sim.names import GainGroup

router = APIRouter(tags=["gains"])


class Preset(BaseModel):
    """A named gain set {group: {name: value}}; values are range-checked against the DP system's schema."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    name: str = Field(description="1-64 characters: letters, digits, space, _ . - (starting with a letter or digit)")
    gains: dict[GainGroup, dict[str, Any]] = Field(description="{group: {name: value}}")


@router.get("/api/presets")
async def list_presets(svc: ServicesDep) -> list[Preset]:
    return svc.presets.list()


@router.post("/api/presets", status_code=201)
async def save_preset(body: Preset, svc: ServicesDep) -> Preset:
    """Save (or replace) a preset; the `preset` command applies it by name."""
    return svc.presets.save(body.name, body.gains, await gain_schema(svc))


async def gain_schema(svc: Services) -> dict | None:
    """The DP system's gain schema (for checking presets), from any running session."""
    if svc.gain_schema is None:
        for rec in list(svc.engine.sessions.values()):
            try:
                svc.gain_schema = (await svc.engine.request(rec.worker, "gains", sid=rec.id))["schema"]
                break
            except CommandError:
                continue
    return svc.gain_schema
