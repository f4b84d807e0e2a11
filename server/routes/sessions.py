"""Sessions: the scenarios to start one from, create/list/get/delete, the latest state, the event log
and the DP system's gains (docs/architecture.md "Server API")."""
from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Response
from pydantic import BaseModel, Field

from server.commands import CreateSession
from server.deps import ControlledSession, EngineDep, ServicesDep, SessionDep
from server.errors import CommandError
from sim.config import scenario_names

router = APIRouter(tags=["sessions"])


class ScenarioInfo(BaseModel):
    name: str
    description: str
    default: bool


class SessionCreated(BaseModel):
    id: str
    control_token: str
    scenario: str
    seed: int
    ws: str
    twin: dict[str, Any] | None = None


class SessionSummary(BaseModel):
    id: str
    scenario: str
    seed: int
    t: float | None = None
    step: int | None = None
    mode: str | None = None
    paused: bool | None = None
    speed: float | None = None
    clients: int
    behind_s: float | None = None
    dp: bool | None = None
    error: str | None = None
    worker: int
    twin: dict[str, Any] | None = None


class Deleted(BaseModel):
    ok: bool = True
    deleted: str


class Gains(BaseModel):
    values: dict[str, dict[str, Any]] = Field(description="{group: {name: value}}")
    schema_: dict[str, Any] = Field(alias="schema", description="{group: JSON schema with unit, range, default}")
    presets: list[str] = Field(description="the DP system's presets and those saved on the server")


class Event(BaseModel):
    step: int
    t: float
    command: dict[str, Any]
    result: dict[str, Any]


STATE_SCHEMA = {"type": "object", "description": "the latest state frame (docs/architecture.md \"Snapshot\")"}


@router.get("/api/scenarios")
async def list_scenarios(svc: ServicesDep) -> list[ScenarioInfo]:
    return svc.scenarios


@router.post("/api/sessions", status_code=201, responses={429: {"description": "the session limit is reached"}})
async def create_session(body: Annotated[CreateSession, Body(default_factory=CreateSession)],
                         svc: ServicesDep) -> SessionCreated:
    """Start a session (a single run or an A/B twin); its control token is in the answer, only here."""
    name = body.scenario or svc.settings.scenario
    if name not in scenario_names():
        raise CommandError(422, f"scenario: unknown scenario {name!r} (allowed: {', '.join(scenario_names())})")
    twin = body.twin.model_dump() if body.twin is not None else None
    rec = await svc.engine.create(name, body.seed, twin)
    return SessionCreated(id=rec.id, control_token=rec.token, scenario=name, seed=body.seed,
                          ws=f"/ws/sessions/{rec.id}", twin=twin)


@router.get("/api/sessions")
async def list_sessions(engine: EngineDep) -> list[SessionSummary]:
    infos = await engine.summaries()
    return [engine.summary(rec, infos.get(sid)) for sid, rec in list(engine.sessions.items())]


@router.get("/api/sessions/{sid}")
async def get_session(rec: SessionDep, engine: EngineDep) -> SessionSummary:
    info = await engine.request(rec.worker, "summary")
    return engine.summary(rec, info.get(rec.id))


@router.get("/api/sessions/{sid}/state", response_class=Response,
            responses={200: {"content": {"application/json": {"schema": STATE_SCHEMA}}}})
async def get_state(rec: SessionDep, engine: EngineDep) -> Response:
    """The latest state frame, as the websocket sends it (the worker's JSON text, passed through)."""
    return Response(await engine.request(rec.worker, "state", sid=rec.id), media_type="application/json")


@router.delete("/api/sessions/{sid}")
async def delete_session(rec: ControlledSession, engine: EngineDep) -> Deleted:
    await engine.delete(rec.id)
    return Deleted(deleted=rec.id)


@router.get("/api/sessions/{sid}/events")
async def get_events(rec: SessionDep, engine: EngineDep, since: int = 0) -> list[Event]:
    """The event log from entry `since` on: enough to replay the session from its seed (server/replay.py)."""
    return await engine.request(rec.worker, "events", sid=rec.id, since=max(0, since))


@router.get("/api/sessions/{sid}/gains", tags=["gains"])
async def get_gains(rec: SessionDep, svc: ServicesDep) -> Gains:
    """The gains of the session's DP system, their schema (units, ranges) and the preset names."""
    out = await svc.engine.request(rec.worker, "gains", sid=rec.id)
    svc.gain_schema = out["schema"]
    out["presets"] = list(dict.fromkeys(list(out["presets"]) + [p["name"] for p in svc.presets.list()]))
    return out
