"""Sessions: the scenarios to start one from, create/list/get/delete, the latest state, the event log
and the DP system's gains (docs/architecture.md "Server API")."""
from __future__ import annotations

from typing import Annotated, Any

import orjson
from fastapi import APIRouter, Body, Query, Response
from pydantic import BaseModel, Field

from server.commands import CreateSession
from server.deps import ControlledSession, EngineDep, ServicesDep, SessionDep
from server.engine import LOG_KEEP
from server.errors import CommandError, responses

router = APIRouter(tags=["sessions"])
Offset = Annotated[int, Query(ge=0, le=1_000_000, description="first item of the page")]
Limit = Annotated[int, Query(ge=1, le=500, description="items per page")]
TOTAL = {"X-Total-Count": {"description": "items in all pages", "schema": {"type": "integer"}}}


class ScenarioInfo(BaseModel):
    name: str
    description: str
    default: bool
    valid: bool = Field(True, description="false: the file was skipped at start (see error)")
    kind: str = Field("scenario", description="scenario, or vessel for an invalid vessel file")
    vessel: str | None = Field(None, description="the vessel file the scenario runs (config/vessels/<vessel>.toml)")
    vessel_name: str | None = Field(None, description="that vessel's name, for grouping the scenarios")
    file: str | None = None
    error: str | None = Field(None, description="why the file was skipped: file, field, allowed range")


class SessionCreated(BaseModel):
    id: str
    control_token: str
    scenario: str
    seed: int
    ws: str
    twin: dict[str, Any] | None = None
    exercise: str | None = None
    trainee: str | None = None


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
    recovering: bool = Field(False, description="being restored after its worker failed")
    recoveries: int = Field(0, description="times it was restored after a worker failure")
    events: int = Field(0, description="entries in its event log")
    trainee: str | None = Field(None, description="the trainee's name given at create")
    exercise: str | None = Field(None, description="the exercise it was started from")
    holder: str = Field("trainee", description="who steers: trainee, or instructor after taking control")
    last_action: dict[str, Any] | None = Field(None, description="{t, type} of the trainee's latest command")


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
EVENT_HEADERS = {"X-Total-Count": {"description": "entries logged in all", "schema": {"type": "integer"}},
                 "X-First-Index": {"description": "the oldest entry still in memory (older ones are gone)",
                                   "schema": {"type": "integer"}},
                 "X-Next-Since": {"description": "`since` of the next page", "schema": {"type": "integer"}}}


def page_response(items: list, headers: dict) -> Response:
    return Response(orjson.dumps(items), media_type="application/json",
                    headers={k: str(v) for k, v in headers.items()})


@router.get("/api/scenarios")
async def list_scenarios(svc: ServicesDep) -> list[ScenarioInfo]:
    """The scenarios to start a session from; invalid configuration files are listed too (valid: false),
    with the reason they were skipped."""
    return svc.scenarios


@router.post("/api/sessions", status_code=201, responses=responses(422, 429, 503, 504))
async def create_session(body: Annotated[CreateSession, Body(default_factory=CreateSession)],
                         svc: ServicesDep) -> SessionCreated:
    """Start a session (a single run or an A/B twin, or an exercise); its control token is in the answer, only
    here."""
    exercise = None
    seed = body.seed
    if body.exercise is not None:
        ex = svc.exercises.get(body.exercise)
        if ex is None:
            bad = next((e for e in svc.exercise_list if e["name"] == body.exercise and not e["valid"]), None)
            why = f"invalid: {bad['error']}" if bad else (f"unknown exercise {body.exercise!r} (allowed: "
                                                           f"{', '.join(svc.exercises) or 'none'})")
            raise CommandError(422, f"exercise: {why}")
        exercise = ex.model_dump(mode="json")
        if body.scenario is not None:         # the exercise on another scenario: its timeline fits any
            exercise["scenario"] = body.scenario
        if "seed" not in body.model_fields_set:
            seed = ex.seed
    name = (exercise or {}).get("scenario") or body.scenario or svc.settings.scenario
    valid = [s["name"] for s in svc.scenarios if s["valid"] and s["kind"] == "scenario"]
    if name not in valid:
        bad = next((s for s in svc.scenarios if s["name"] == name and s["kind"] == "scenario"), None)
        why = f"invalid: {bad['error']}" if bad else f"unknown scenario {name!r} (allowed: {', '.join(valid)})"
        raise CommandError(422, f"scenario: {why}")
    twin = body.twin.model_dump() if body.twin is not None else None
    rec = await svc.engine.create(name, seed, twin, exercise, body.trainee)
    return SessionCreated(id=rec.id, control_token=rec.token, scenario=name, seed=seed,
                          ws=f"/ws/sessions/{rec.id}", twin=twin, exercise=body.exercise, trainee=body.trainee)


@router.get("/api/sessions", responses={200: {"headers": TOTAL}})
async def list_sessions(engine: EngineDep, offset: Offset = 0, limit: Limit = 100) -> list[SessionSummary]:
    """The sessions running, a page at a time (X-Total-Count: all of them)."""
    infos = await engine.summaries()
    recs = list(engine.sessions.values())
    rows = [engine.summary(rec, infos.get(rec.id)) for rec in recs[offset:offset + limit]]
    return page_response(rows, {"X-Total-Count": len(recs)})


@router.get("/api/sessions/{sid}", responses=responses(404, 503, 504))
async def get_session(rec: SessionDep, engine: EngineDep) -> SessionSummary:
    info = rec.info
    if not rec.recovering:
        info = (await engine.request(rec.worker, "summary")).get(rec.id, rec.info)
    return engine.summary(rec, info)


@router.get("/api/sessions/{sid}/state", response_class=Response,
            responses={200: {"content": {"application/json": {"schema": STATE_SCHEMA}}}, **responses(404, 503, 504)})
async def get_state(rec: SessionDep, engine: EngineDep) -> Response:
    """The latest state frame, as the websocket sends it (the worker's JSON text, passed through)."""
    return Response(await engine.state(rec), media_type="application/json")


@router.delete("/api/sessions/{sid}", responses=responses(401, 403, 404))
async def delete_session(rec: ControlledSession, engine: EngineDep) -> Deleted:
    await engine.delete(rec.id)
    return Deleted(deleted=rec.id)


@router.get("/api/sessions/{sid}/events", responses={200: {"headers": EVENT_HEADERS}, **responses(401, 403, 404)})
async def get_events(rec: ControlledSession, engine: EngineDep,
                     since: Annotated[int, Query(ge=0, le=2**62, description="index of the first entry")] = 0,
                     limit: Annotated[int, Query(ge=1, le=LOG_KEEP, description="entries per page")] = 1000
                     ) -> list[Event]:
    """The event log from entry `since` on, a page at a time: enough to replay the session from its seed
    (server/replay.py). Needs the session's control token (or the instructor's). The server keeps the
    latest entries of each session in memory; X-First-Index says which is the oldest still there."""
    rows, first = engine.events(rec, since, limit)
    nxt = max(since, first) + len(rows)
    body = b"[" + b",".join(rows) + b"]"       # kept as JSON: a page is a join, never a serialisation
    return Response(body, media_type="application/json",
                    headers={"X-Total-Count": str(rec.log_count), "X-First-Index": str(first),
                             "X-Next-Since": str(nxt)})


@router.get("/api/sessions/{sid}/gains", tags=["gains"], responses=responses(404, 503, 504))
async def get_gains(rec: SessionDep, svc: ServicesDep) -> Gains:
    """The gains of the session's DP system, their schema (units, ranges) and the preset names."""
    out = await svc.engine.session_request(rec, "gains")
    out["presets"] = list(dict.fromkeys(list(out["presets"]) + svc.presets.names()))
    return out
