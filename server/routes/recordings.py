"""Recorded sessions (server/store.py, server/recording.py): list, replay frames, debrief, export, import.

A recording is read with the instructor's token, or with the control token of the session it records
(kept as its hash, so the trainee replays their own run after a server restart too). Listing and
importing need the instructor's token. Replay and debrief compute off the event loop (server/recording.py).
"""
from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi.params import Security
from fastapi.security import APIKeyHeader
from pydantic import BaseModel, Field

from server.deps import TOKEN_HEADER, Instructor, ServicesDep
from server.errors import CommandError, responses
from server.recording import MAX_FRAMES

router = APIRouter(prefix="/api/recordings", tags=["recordings"])
token_header = APIKeyHeader(name=TOKEN_HEADER, scheme_name="ControlToken", auto_error=False)
Step = Annotated[int, Query(ge=0, le=2**40, description="step index (clamped to the recording's last step)")]
TOTAL = {"X-Total-Count": {"description": "items in all pages", "schema": {"type": "integer"}}}


class RecordingSummary(BaseModel):
    id: str
    scenario: str
    seed: int
    vessel: str | None = None
    exercise: str | None = None
    trainee: str | None = None
    started_at: float
    ended_at: float | None = None
    end_reason: str | None = None
    origin: str | None = None
    running: bool = Field(description="the session is still running on this server")
    last_step: int = Field(description="the last step recorded (a running session's latest)")
    dt: float = Field(description="physics step [s]")
    duration_s: float
    twin: dict[str, Any] | None = None
    events: int | None = Field(None, description="event-log entries recorded")
    checkpoints: int | None = Field(None, description="state checkpoints stored (seek points)")


class Frames(BaseModel):
    last_step: int
    dt: float
    frames: list[dict[str, Any]] = Field(description="state frames as the live stream's (the session key says "
                                                     "replay: true)")


def _replays(svc):
    if svc.replays is None:
        raise CommandError(503, "recording: this server records nothing (started with --no-record)")
    return svc.replays


async def _readable(svc, sid: str, token: str | None) -> dict:
    rp = _replays(svc)
    row = await asyncio.to_thread(rp.row, sid)
    if token is None:
        raise CommandError(401, f"{TOKEN_HEADER}: missing: a recording is read with its session's control token "
                                "or the instructor's")
    if not rp.may_read(row, token, svc.is_instructor(token)):
        raise CommandError(403, f"{TOKEN_HEADER}: neither the control token of session {sid} nor the instructor's")
    return row


Token = Annotated[str | None, Security(token_header)]


@router.get("", responses={200: {"headers": TOTAL}, **responses(401, 403, 503)})
async def list_recordings(svc: ServicesDep, _: Instructor,
                          offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
                          limit: Annotated[int, Query(ge=1, le=500)] = 100) -> list[RecordingSummary]:
    """Every recorded session, newest first (the instructor's token)."""
    rows, total = await asyncio.to_thread(_replays(svc).list, offset, limit)
    return Response(_json(rows), media_type="application/json", headers={"X-Total-Count": str(total)})


@router.post("/import", status_code=201, responses=responses(401, 403, 413, 422, 503),
             openapi_extra={"requestBody": {"required": True, "content": {"application/json": {"schema": {
                 "$ref": "#/components/schemas/RecordingFile"}}}}})
async def import_recording(request: Request, svc: ServicesDep, _: Instructor,
                           name: Annotated[str, Query(max_length=150, description="the file's name, kept with "
                                                                                  "it")] = "") -> RecordingSummary:
    """Store a recording exported by another server under a new id (the instructor's token). A file that is
    not one, or does not replay here, is refused (422) and nothing is stored."""
    rp = _replays(svc)
    body = await request.body()
    return Response(await rp.compute("import", "", body, name), status_code=201, media_type="application/json")


@router.get("/{sid}", responses=responses(401, 403, 404, 503))
async def get_recording(sid: str, svc: ServicesDep, token: Token) -> RecordingSummary:
    await _readable(svc, sid, token)
    return await asyncio.to_thread(_replays(svc).info, sid)


@router.get("/{sid}/frame", responses=responses(401, 403, 404, 422, 503))
async def get_frame(sid: str, svc: ServicesDep, token: Token, step: Step = 0) -> dict[str, Any]:
    """The state frame at `step`, recomputed from the seed and the recorded commands (the live frame, bit
    for bit), from the nearest checkpoint."""
    await _readable(svc, sid, token)
    rp = _replays(svc)
    return Response(await rp.compute("frame", sid, step), media_type="application/json")


@router.get("/{sid}/frames", responses=responses(401, 403, 404, 422, 503))
async def get_frames(sid: str, svc: ServicesDep, token: Token, step: Step = 0,
                     count: Annotated[int, Query(ge=1, le=MAX_FRAMES, description="frames")] = 25,
                     stride: Annotated[int, Query(ge=1, le=250, description="steps between two frames")] = 5
                     ) -> Frames:
    """`count` frames from `step` on, `stride` steps apart: what the replay view plays."""
    await _readable(svc, sid, token)
    rp = _replays(svc)
    return Response(await rp.compute("frames", sid, step, count, stride), media_type="application/json")


@router.get("/{sid}/debrief", responses=responses(401, 403, 404, 503))
async def get_debrief(sid: str, svc: ServicesDep, token: Token) -> dict[str, Any]:
    """Time in each mode, the largest deviations and the time beyond the warning and alarm limits (the
    exercise's objectives: the alarm at its limit, the warning at half of it; else the console's 0.15 / 0.3 m,
    5 / 10°), every alarm with the operator's reaction, the energy at model and full scale, the exercise's
    objectives, and a trace per simulated second: one replay of the session (continued as it grows)."""
    await _readable(svc, sid, token)
    rp = _replays(svc)
    return Response(await rp.compute("debrief", sid), media_type="application/json")


@router.get("/{sid}/debrief.csv", responses={200: {"content": {"text/csv": {}}}, **responses(401, 403, 404, 503)})
async def get_debrief_csv(sid: str, svc: ServicesDep, token: Token) -> Response:
    await _readable(svc, sid, token)
    rp = _replays(svc)
    return Response(await rp.compute("debrief_csv", sid), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="debrief-{sid}.csv"'})


@router.get("/{sid}/export", responses={200: {"content": {"application/json": {}}}, **responses(401, 403, 404,
                                                                                                  503)})
async def export_recording(sid: str, svc: ServicesDep, token: Token) -> Response:
    """The recording as one JSON file (session, every event-log entry); POST it to /api/recordings/import
    of another server."""
    await _readable(svc, sid, token)
    rp = _replays(svc)
    return Response(await rp.compute("export", sid), media_type="application/json",
                    headers={"Content-Disposition": f'attachment; filename="recording-{sid}.json"'})


def _json(obj) -> bytes:
    import orjson
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)
