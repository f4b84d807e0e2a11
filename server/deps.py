"""FastAPI dependencies: the app's services (set up in server/app.py) and the session of a route.

    async def route(rec: SessionDep): ...            # the session {sid}, or 404
    async def route(rec: ControlledSession): ...     # ... and the caller holds its control token (401/403)
    async def route(who: Writer): ...                # any session's token or the instructor's (presets)
    async def route(_: Instructor): ...              # the instructor's token only (401/403)

The instructor's token (--instructor-token) stands for every session's.
"""
from __future__ import annotations

import hmac
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Depends, Security
from fastapi.requests import HTTPConnection
from fastapi.security import APIKeyHeader

from server.engine import Engine, SessionRecord
from server.errors import CommandError
from server.presets import PresetStore, owner_of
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
    invalid: list[dict]                   # configuration files skipped at start, with their reason
    exercises: dict = None                # name -> sim.exercise.Exercise (config/exercises, valid ones)
    exercise_list: list = None            # GET /api/exercises: the valid ones and the invalid files
    viewer: Any = None                    # server.viewer.HullView while the 3D view runs
    metrics: Any = None                   # the prometheus-client registry of GET /metrics
    replays: Any = None                   # server.recording.Replays: recorded sessions (None: not recording)

    def is_instructor(self, token: str | None) -> bool:
        mine = self.settings.instructor_token
        return token is not None and mine is not None and hmac.compare_digest(token.encode(), mine.encode())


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


def require_token(rec: SessionDep, svc: ServicesDep,
                  token: Annotated[str | None, Security(token_header)]) -> SessionRecord:
    if token is None:
        raise CommandError(401, f"{TOKEN_HEADER}: missing: this needs the session's control token "
                                "(returned by POST /api/sessions); without it a client can watch but not steer")
    if not rec.token_ok(token) and not svc.is_instructor(token):
        raise CommandError(403, f"{TOKEN_HEADER}: does not match the control token of session {rec.id}")
    return rec


ControlledSession = Annotated[SessionRecord, Depends(require_token)]


def caller_is_instructor(svc: ServicesDep, token: Annotated[str | None, Security(token_header)]) -> bool:
    return svc.is_instructor(token)


# True when the request carries the instructor's token (a route that also needs ControlledSession).
AsInstructor = Annotated[bool, Depends(caller_is_instructor)]


def require_instructor(svc: ServicesDep, token: Annotated[str | None, Security(token_header)]) -> bool:
    if svc.settings.instructor_token is None:
        raise CommandError(403, f"{TOKEN_HEADER}: this server has no instructor (start it with --instructor-token "
                                "or DP_INSTRUCTOR_TOKEN)")
    if token is None:
        raise CommandError(401, f"{TOKEN_HEADER}: missing: this needs the instructor's token")
    if not svc.is_instructor(token):
        raise CommandError(403, f"{TOKEN_HEADER}: not the instructor's token")
    return True


Instructor = Annotated[bool, Depends(require_instructor)]


@dataclass
class Author:
    """Who writes a preset: the hash of their token, and whether it is the instructor's."""
    owner: str
    instructor: bool


def require_writer(svc: ServicesDep, token: Annotated[str | None, Security(token_header)]) -> Author:
    if token is None:
        raise CommandError(401, f"{TOKEN_HEADER}: missing: saving or deleting a preset needs a control token "
                                "(of a running session, from POST /api/sessions, or the instructor's)")
    if svc.is_instructor(token):
        return Author(owner_of(token), True)
    if not any(rec.token_ok(token) for rec in list(svc.engine.sessions.values())):
        raise CommandError(403, f"{TOKEN_HEADER}: not the control token of any running session")
    return Author(owner_of(token), False)


Writer = Annotated[Author, Depends(require_writer)]
