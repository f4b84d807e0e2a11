"""WS /ws/sessions/{sid}?rate=20&token=...: state frames out, commands in (docs/architecture.md
"Server API"). Without the token a connection watches only. The Origin must be this host (and the
Host one the server answers to: server/guard.py).

Every message gets an answer: an ack, or an error naming what was wrong. A client may send --ws-rate
messages per second (--ws-burst at once); the excess is answered with a rate-limit error and never
parsed, so a flood costs its sender, not the other clients. Messages are at most MAX_WS_MESSAGE bytes
and nested at most MAX_JSON_DEPTH deep, checked before they are parsed."""
from __future__ import annotations

import asyncio
import contextlib
import json
import logging

from fastapi import APIRouter, WebSocket
from pydantic import ValidationError
from starlette.websockets import WebSocketDisconnect, WebSocketState

from server.commands import COMMANDS, MAX_RATE, SubscribeMsg, parse_command
from server.deps import Services, ServicesDep
from server.engine import SessionRecord
from server.errors import CommandError, validation_detail
from server.guard import origin_allowed
from server.limits import MAX_JSON_DEPTH, MAX_WS_MESSAGE, TokenBucket, json_too_deep
from server.streaming import ClientStream
from server.tasks import spawn

log = logging.getLogger("server.stream")
router = APIRouter()
ACK_TIMEOUT_S = 15.0
__all__ = ["router", "origin_allowed"]


@router.websocket("/ws/sessions/{sid}")
async def ws_session(websocket: WebSocket, sid: str, svc: ServicesDep, rate: float = 20.0, token: str | None = None):
    engine = svc.engine
    if not origin_allowed(websocket.headers.get("origin"), websocket.headers.get("host"),
                          svc.settings.allow_origin):
        log.warning("websocket refused: origin %s is not this host", websocket.headers.get("origin"))
        await websocket.close(code=1008, reason="origin not allowed")
        return
    await websocket.accept()
    rec = engine.sessions.get(sid)
    if rec is None:
        await websocket.send_text(json.dumps({"type": "error", "message": f"session: no session {sid!r}"}))
        await websocket.close(code=4404, reason="no such session")
        return
    notes = []
    if not (rate == rate and 0.5 <= rate <= MAX_RATE):
        used = min(max(rate, 0.5), MAX_RATE) if rate == rate else 20.0
        notes.append(f"rate: {rate:g} Hz is outside the allowed range [0.5, {MAX_RATE:g}] Hz; using {used:g} Hz")
        rate = used
    can_control = rec.token_ok(token) or svc.is_instructor(token)
    if token is not None and not can_control:
        notes.append(f"token: does not match the control token of session {sid}; this connection can watch "
                     "but not steer")
    client = ClientStream(websocket, sid, rate, can_control)
    client.instructor = svc.is_instructor(token)    # before attach: the instructor's grid is not a console
    try:
        engine.attach(rec, client)
    except CommandError as err:
        await websocket.send_text(json.dumps({"type": "error", "message": err.message}))
        await websocket.close(code=1013, reason="too many clients")
        return
    for n in notes:
        client.send_message({"type": "error", "message": n})
    client.send_message({"type": "hello", "session": sid, "rate": rate, "control": can_control,
                         "instructor": client.instructor, "holder": rec.holder, "dp": engine.dp_available})
    sender = spawn(client.run_sender(), name=f"ws-sender-{client.id}")
    bucket = TokenBucket(svc.settings.ws_rate, svc.settings.ws_burst)
    try:
        while not client.closed and not client.session_gone:
            await client.room()        # replies not taken yet hold up reading this client, no one else
            msg = await websocket.receive()
            if msg["type"] == "websocket.disconnect":
                break
            if not bucket.take():
                client.rate_limited += 1
                client.send_message({"type": "error", "message": f"rate limit: more than {svc.settings.ws_rate:g} "
                                     f"messages per second (burst {svc.settings.ws_burst}) from this connection; "
                                     "message ignored"})
                continue
            text = msg.get("text")
            if text is None and msg.get("bytes") is not None:
                try:
                    text = msg["bytes"].decode()
                except UnicodeDecodeError:
                    client.send_message({"type": "error", "message": "message: not UTF-8 text"})
                    continue
            try:
                await handle_message(svc, rec, client, text or "")
            except Exception as err:     # a bug must cost one message, not the connection
                log.exception("websocket message of session %s failed", rec.id)
                client.send_message({"type": "error", "message": f"internal error: {type(err).__name__}"})
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        engine.detach(rec, client)
        client.closed = True
        client.wake.set()
        with contextlib.suppress(asyncio.TimeoutError, Exception):
            await asyncio.wait_for(sender, 1.0)
        sender.cancel()
        if websocket.application_state != WebSocketState.DISCONNECTED:
            with contextlib.suppress(Exception):
                await websocket.close()


async def handle_message(svc: Services, rec: SessionRecord, client: ClientStream, text: str) -> None:
    if len(text) > MAX_WS_MESSAGE:
        client.send_message({"type": "error", "message": f"message: {len(text)} characters is over the limit of "
                                                         f"{MAX_WS_MESSAGE} (allowed range [0, {MAX_WS_MESSAGE}])"})
        return
    if json_too_deep(text):
        client.send_message({"type": "error", "message": f"message: JSON nested deeper than {MAX_JSON_DEPTH} "
                                                         "levels"})
        return
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as err:
        client.send_message({"type": "error", "message": f"malformed JSON: {err}"})
        return
    if not isinstance(data, dict):
        client.send_message({"type": "error", "message": "message: must be a JSON object with a \"type\""})
        return
    kind = data.pop("type", None)
    if not isinstance(kind, str):
        client.send_message({"type": "error", "message": "type: missing (a string: subscribe or one of "
                                                        f"{', '.join(COMMANDS)})"})
        return
    if kind == "subscribe":
        try:
            sub = SubscribeMsg.model_validate(data)
        except ValidationError as err:
            client.send_message({"type": "error", "command": kind, "message": validation_detail(err, SubscribeMsg)})
            return
        client.set_rate(sub.rate)
        svc.engine.update_rate(rec)
        client.send_message({"type": "ack", "command": kind, "result": {"rate": sub.rate}})
        return
    if kind not in COMMANDS:
        client.send_message({"type": "error", "command": kind,
                             "message": f"type: unknown message type {kind!r} (allowed: subscribe, "
                                        f"{', '.join(COMMANDS)})"})
        return
    if not client.can_control:
        client.send_message({"type": "error", "command": kind,
                             "message": "token: this connection has no control token (connect with "
                                        "?token=<control_token>); it can watch but not steer"})
        return
    try:
        cmd = svc.presets.resolve(parse_command(kind, data))
        fut = svc.engine.submit_command(rec, cmd, client.instructor)
    except CommandError as err:
        client.send_message({"type": "error", "command": kind, "message": err.message})
        return
    # Commands go to the worker in order; the ack follows when it answers, without holding up reading.
    spawn(_ack(client, kind, fut), name=f"ws-ack-{client.id}")


async def _ack(client: ClientStream, kind: str, fut: asyncio.Future) -> None:
    try:
        out = await asyncio.wait_for(fut, ACK_TIMEOUT_S)
    except CommandError as err:
        client.send_message({"type": "error", "command": kind, "message": err.message})
    except TimeoutError:
        client.send_message({"type": "error", "command": kind, "message": f"{kind}: no answer in time"})
    else:
        client.send_message({"type": "ack", "command": kind, **out})
