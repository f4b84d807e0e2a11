"""FastAPI dependencies: the app's services (set up in server/app.py) and the session of a route.

    async def route(rec: SessionDep): ...            # the session {sid}, or 404
    async def route(rec: ControlledSession): ...     # ... and the caller holds its control token (401/403)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Depends, Security
from fastapi.requests import HTTPConnection
from fastapi.security import APIKeyHeader

from server.engine import Engine, SessionRecord
from server.errors import CommandError
from server.presets import PresetStore
from server.settings import Settings
from server.thesis import ThesisRuns
from server.twin_jobs import Helper

TOKEN_HEADER = "X-Control-Token"


@dataclass
class Services:
    """What the routes share, one per app (app.state.services)."""
    settings: Settings
    engine: Engine
    presets: PresetStore
    helper: Helper
    thesis: ThesisRuns
    scenarios: list[dict]
    viewer: Any = None                    # server.viewer.HullView while the 3D view runs
    gain_schema: dict | None = None       # the DP system's gain schema, once a session reported it
    metrics: Any = None                   # the prometheus-client registry of GET /metrics


def services(conn: HTTPConnection) -> Services:
    return conn.app.state.services


ServicesDep = Annotated[Services, Depends(services)]


def engine(svc: ServicesDep) -> Engine:
    return svc.engine


EngineDep = Annotated[Engine, Depends(engine)]


def session(sid: str, eng: EngineDep) -> SessionRecord:
    return eng.get(sid)


SessionDep = Annotated[SessionRecord, Depends(session)]

# The token travels in a header; declared as an API key so /docs offers to fill it in.
token_header = APIKeyHeader(name=TOKEN_HEADER, scheme_name="ControlToken", auto_error=False,
                            description="the session's control token (from POST /api/sessions); without it a "
                                        "client can watch but not steer")


def require_token(rec: SessionDep, token: Annotated[str | None, Security(token_header)]) -> SessionRecord:
    if token is None:
        raise CommandError(401, f"{TOKEN_HEADER}: missing: commands need the session's control token "
                                "(returned by POST /api/sessions); without it a client can watch but not steer")
    if not rec.token_ok(token):
        raise CommandError(403, f"{TOKEN_HEADER}: does not match the control token of session {rec.id}")
    return rec


ControlledSession = Annotated[SessionRecord, Depends(require_token)]
